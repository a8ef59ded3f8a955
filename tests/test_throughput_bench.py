"""benchmarks/env_throughput.py runs, with its default lot bank (as many lots as lots) and without."""

import json
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))
import env_throughput  # noqa: E402


@pytest.mark.parametrize("bank,want", [(None, 3), ("0", 0), ("5", 5)])
def test_env_throughput_runs(tmp_path, bank, want):
    out = tmp_path / "t.json"
    argv = ["--scenarios", "parallel", "--lots", "3", "--steps", "2", "--repeats", "1", "--json", str(out)]
    env_throughput.main(argv + ([] if bank is None else ["--lot-bank", bank]))
    (r,) = json.loads(out.read_text())["results"]
    assert r["lot_bank"] == want and r["steps_per_s"] > 0 and r["lots"] == 3


def test_env_throughput_rejects_a_bad_lot_bank():
    with pytest.raises(SystemExit):
        env_throughput.main(["--lot-bank", "many"])
