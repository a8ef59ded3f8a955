"""Outputs are whole or absent: atomic writes, and one-line errors when a write fails.

The tests run as root on CI, where permission bits do not stop a write, so a failing write is
made with a path whose parent is a regular file (``ENOTDIR``), and an interrupted one with an
exception raised inside the write.
"""

import json
import os

import pytest

from jaxpark.fileio import WriteError, atomic_write, write_json

import casekit


def _listing(directory):
    return sorted(os.listdir(directory))


def test_a_finished_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "out.json"
    write_json(path, {"a": 1})
    write_json(path, {"a": 2})
    assert json.loads(path.read_text()) == {"a": 2}
    assert _listing(tmp_path) == ["out.json"]


def test_an_interrupted_write_keeps_the_old_file_whole(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old content\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(path) as f:
            f.write("half of the new")
            raise KeyboardInterrupt
    assert path.read_text() == "old content\n"
    assert _listing(tmp_path) == ["out.txt"]


def test_a_failed_write_is_one_line_naming_the_path(tmp_path):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    target = blocker / "out.json"
    with pytest.raises(WriteError) as err:
        write_json(target, {"a": 1})
    message = str(err.value)
    assert message.startswith(f"cannot write {target}: ") and "\n" not in message
    assert _listing(tmp_path) == ["not_a_dir"]


def test_evaluate_keeps_its_results_when_the_json_cannot_be_written(tmp_path, capsys, monkeypatch):
    from jaxpark import evaluate

    blocker = tmp_path / "f"
    blocker.write_text("")
    result = {"n": 1, "strict_success": 1.0, "per_case": []}
    monkeypatch.setattr(evaluate, "evaluate", lambda *a, **k: dict(result))

    class Policy:
        env_config = None

        def with_env(self, overrides):
            return self

    import jaxpark.policies
    monkeypatch.setattr(jaxpark.policies, "load_policy", lambda d: Policy())
    cases = tmp_path / "cases.json"
    casekit.write(cases, [casekit.case_dict(moving=[])])
    code = evaluate.main(["--policy", "p", "--cases", str(cases), "--json", str(blocker / "eval.json")])
    out, err = capsys.readouterr()
    assert code == 1
    assert json.loads(out.strip().splitlines()[-1])["strict_success"] == 1.0   # printed, not lost
    assert err.strip() == f"error: cannot write {blocker / 'eval.json'}: Not a directory"


def test_make_cases_and_render_refuse_an_unwritable_output_in_one_line(tmp_path, capsys):
    from jaxpark import make_cases, render

    blocker = tmp_path / "f"
    blocker.write_text("")
    assert make_cases.main(["--scenario", "parallel", "-n", "2", "--out", str(blocker / "c.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: cannot write ") and "\n" not in err
    cases = tmp_path / "cases.json"
    casekit.write(cases, [casekit.case_dict(moving=[])])
    assert render.main(["--cases", str(cases), "--out", str(blocker / "lot.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err
    assert _listing(tmp_path) == ["cases.json", "f"]
