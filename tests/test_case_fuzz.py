"""A fuzzer over case files: every mutation of a valid file is a valid case or a CaseError.

Mutations of the decoded JSON (a field removed, or replaced by a value of another type or an
absurd one) and of the raw text (truncated, bytes replaced, nested junk) are written to disk and
loaded; ``load_cases`` must return cases that pass ``case_problems`` or raise ``CaseError`` with
a message that names the file, never another exception. Seeded, so a failure reproduces.
"""

import copy
import json
import random

import pytest

import jaxpark
from jaxpark.cases import case_problems

import casekit

ODD_VALUES = [None, True, "x", "", [], {}, [1, 2], {"a": 1}, -1.0, 0.0, 1e30, -1e30, float("nan"), 1e-30, 7,
              [[[]]], "NaN", 2 ** 70]


def _paths(node, prefix=()):
    """Every (container, key) path in a decoded JSON value."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


def _parent(data, path):
    for k in path[:-1]:
        data = data[k]
    return data


def _mutate_json(data, rng):
    data = copy.deepcopy(data)
    path = rng.choice(list(_paths(data)))
    parent, key = _parent(data, path), path[-1]
    if rng.random() < 0.3:
        del parent[key]
    else:
        parent[key] = copy.deepcopy(rng.choice(ODD_VALUES))
    return json.dumps(data, allow_nan=True)


def _mutate_text(text, rng):
    kind = rng.randrange(4)
    if kind == 0:
        return text[: rng.randrange(len(text))]
    if kind == 1:
        i = rng.randrange(len(text))
        return text[:i] + rng.choice(["\x00", "}", "]", ",", "\"", "\\", "\ufffd", "[" * 5000]) + text[i + 1:]
    if kind == 2:
        return "[" * rng.choice([10, 3000, 100000])
    return text.replace(rng.choice(["1", "0", "e", "."]), rng.choice(["", "-", "x", "1e999"]), 1)


@pytest.fixture(scope="module")
def valid_file():
    cases = [casekit.case_dict(name="a"), casekit.case_dict(name="b", moving=[])]
    return {"format": casekit.FORMAT, "cases": cases}


def test_every_mutated_case_file_is_a_case_or_a_case_error(tmp_path, valid_file):
    rng = random.Random(20261216)
    text = json.dumps(valid_file)
    outcomes = {"valid": 0, "refused": 0}
    for trial in range(1000):
        mutated = _mutate_json(valid_file, rng) if trial % 2 == 0 else _mutate_text(text, rng)
        path = tmp_path / f"fuzz{trial}.json"
        path.write_bytes(mutated.encode("utf-8", "surrogatepass"))
        try:
            cases = jaxpark.load_cases(path)
        except jaxpark.CaseError as e:
            assert str(path) in str(e), str(e)
            outcomes["refused"] += 1
            continue
        for case in cases:
            assert not case_problems(case), (trial, mutated)
        outcomes["valid"] += 1
    assert outcomes["refused"] > 600 and outcomes["valid"] > 20, outcomes


def test_a_directory_and_nested_junk_are_case_errors(tmp_path):
    with pytest.raises(jaxpark.CaseError, match="is a directory"):
        jaxpark.load_cases(tmp_path)
    junk = tmp_path / "junk.json"
    junk.write_text("[" * 200000)
    with pytest.raises(jaxpark.CaseError, match=str(junk)):
        jaxpark.load_cases(junk)
