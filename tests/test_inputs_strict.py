"""Strict JSON input (SPEC.md R020-R026) and generator feasibility (R208-R209): regression tests of issue 12."""

from __future__ import annotations

import json
import signal

import pytest
from click.testing import CliRunner

from ostlab.cli import cli
from ostlab.spec.errors import InputError
from ostlab.spec.jsontext import MAX_INT_DIGITS, MAX_JSON_DEPTH, get_json_depth, get_json_text, parse_json_text
from ostlab.spec.scenario import compute_distinct_object_count, generate_scenario, load_scenario, parse_scenario
from ostlab.spec.world import Area

SCENARIO = '{"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 8, "height": 4}, "objects": []}'


def invoke(*args, input=None):
    return CliRunner().invoke(cli, list(args), input=input, prog_name="ostlab")


def test_R020_every_input_goes_through_the_strict_reader(tmp_path):
    """A scenario file, standard input, a fault file and a problem file all refuse the same bad text."""
    bad = '{"format": "ostlab-scenario/1", "agents": 2, "agents": 3, "objects": []}'
    (tmp_path / "s.json").write_text(bad)
    for args, stdin in ((["run", str(tmp_path / "s.json"), "--no-trace"], None), (["run", "-", "--no-trace"], bad),
                        (["run", "--no-trace", "--faults", str(tmp_path / "s.json")], None),
                        (["schedule", str(tmp_path / "s.json")], None), (["schedule", "-"], bad)):
        r = invoke(*args, input=stdin)
        assert r.exit_code == 2 and 'duplicate key "agents"' in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1


def test_R020_non_utf8_is_refused():
    with pytest.raises(InputError, match="not UTF-8"):
        parse_json_text(b"\xff\xfe{}", source="x.json")


def test_R021_duplicate_keys_are_named_at_any_depth():
    with pytest.raises(InputError, match='duplicate key "c"'):
        parse_json_text('{"a": 1, "b": {"c": 1, "c": 2}}')
    assert parse_json_text('{"a": {"c": 1}, "b": {"c": 2}}') == {"a": {"c": 1}, "b": {"c": 2}}  # same key, two objects


def test_R022_depth_is_measured_outside_strings():
    assert get_json_depth(b'{"a": "[[[[", "b": [[1]]}') == 3
    assert get_json_depth(b'["\\"[[", {"x": "\\\\"}]') == 2
    ok = "[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH
    assert parse_json_text(ok) is not None
    assert get_json_depth(b"[" * 5000 + b"]" * 5000) == 5000 and get_json_depth(b"[[[", limit=10) == 3
    with pytest.raises(InputError, match="nested more than 100 levels deep"):
        parse_json_text("[" * 100_001 + "]" * 100_001)
    with pytest.raises(InputError, match="nested more than 100 levels deep"):
        parse_json_text("[" * 101 + "]" * 101)
    with pytest.raises(InputError, match="nested more than 100 levels deep"):
        parse_json_text("[" * 100_000)  # unbalanced


def test_R023_huge_numbers_are_refused_before_conversion():
    with pytest.raises(InputError, match="5000 digits"):
        parse_json_text('{"seed": ' + "9" * 5000 + "}")
    assert parse_json_text('"' + "9" * 5000 + '"') == "9" * 5000  # digits in a string are text
    assert parse_json_text("9" * MAX_INT_DIGITS) == int("9" * MAX_INT_DIGITS)


@pytest.mark.parametrize("text", ["NaN", "[Infinity]", '{"a": -Infinity}', "1e999", "[-1e400]"])
def test_R024_non_finite_numbers_are_refused(text):
    with pytest.raises(InputError, match="R024"):
        parse_json_text(text)


def test_R025_messages_use_json_names():
    with pytest.raises(InputError) as e:
        parse_scenario({"format": "ostlab-scenario/1", "agents": None, "objects": []})
    assert "got null" in str(e.value) and "None" not in str(e.value)
    with pytest.raises(InputError) as e:
        parse_scenario({"format": "ostlab-scenario/1", "agents": 2, "objects": {}})
    assert "must be an array, got object" in str(e.value)
    with pytest.raises(InputError) as e:
        parse_scenario({"format": "ostlab-scenario/1", "agents": 2, "area": [], "objects": []})
    assert "got array" in str(e.value) and "list" not in str(e.value)
    assert get_json_text(None) == "null" and get_json_text(True) == "true"
    from ostlab.harness.wire import WireError, check_reply

    with pytest.raises(WireError) as w:
        check_reply({"in_reply_to": 1, "type": "schedule_ok", "schedule": [], "makespan": None}, 1, "schedule_ok")
    assert 'makespan: null is not of type "integer"' in str(w.value) and "None" not in str(w.value)


def test_R026_serve_answers_after_hostile_lines():
    init = json.dumps({"id": 9, "type": "init", "protocol": "ostlab-conform/2", "levels": ["schedule"]})
    lines = [b'{"id": 1, "type": "schedule", "problem": ' + b"9" * 5000 + b"}", b"[" * 100_000,
             b'{"id": 1, "id": 2}', b"\xff\xfe", b'{"id": 3, "type": "schedule"}', init.encode()]
    r = CliRunner().invoke(cli, ["serve"], input=b"\n".join(lines) + b"\n", prog_name="ostlab")
    assert r.exit_code == 0, r.output
    replies = [json.loads(x) for x in r.stdout.splitlines()]
    assert [x["type"] for x in replies] == ["error"] * 5 + ["init_ok"]
    assert "5000 digits" in replies[0]["message"] and "nested" in replies[1]["message"]
    assert 'duplicate key "id"' in replies[2]["message"] and "UTF-8" in replies[3]["message"]
    assert "lacks the field" in replies[4]["message"]


def test_R205_seed_is_bounded_so_traces_can_store_it(tmp_path):
    with pytest.raises(InputError, match="seed"):
        parse_scenario(json.loads(SCENARIO[:-1] + ', "seed": ' + str(2 ** 64) + "}"))
    r = invoke("check", "-n", "1", "-m", "1", "--seed", str(10 ** 30))
    assert r.exit_code == 2 and "--seed" in r.stderr


@pytest.mark.parametrize("w, h, n, nmax", [(1, 2, 1, 1), (2, 2, 1, 1), (2, 2, 2, 2), (3, 1, 1, 5)])
def test_R208_generator_refuses_more_objects_than_exist(w, h, n, nmax):
    k = compute_distinct_object_count(Area(w, h), min(nmax, n))
    s = generate_scenario(n, k, 0, nmax=nmax, area=Area(w, h))  # exactly as many: every one drawn
    assert len({o.key for o in s.objects}) == k
    with pytest.raises(InputError, match=f"asks for {k + 1} objects .* only {k} distinct"):
        generate_scenario(n, k + 1, 0, nmax=nmax, area=Area(w, h))


def test_R208_issue_commands_end_with_exit_2():
    """The two commands of issue 12 that never ended: refused at once (an alarm guards the test)."""
    old = signal.signal(signal.SIGALRM, lambda *a: (_ for _ in ()).throw(TimeoutError("hang")))
    signal.alarm(20)
    try:
        for args in (["-n", "1", "-m", "3", "-s", "0", "--width", "1", "--height", "2"],
                     ["-n", "1", "-m", "13", "-s", "0", "--width", "2", "--height", "2"]):
            r = invoke("scenario", "generate", *args)
            assert r.exit_code == 2 and "--objects" in r.stderr and "distinct objects" in r.stderr
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_R208_one_cell_area_without_objects():
    assert generate_scenario(1, 0, 0, area=Area(1, 1)).objects == ()


def test_R209_redraw_loops_of_the_corpus_and_benchmarks_are_feasible():
    """The fixed parameters of the other redraw loops admit their object counts (R208's count)."""
    from ostlab.harness import vectors

    for side, n, m in ((16, 4, 8), (40, 8, 24), (60, 10, 40)):  # vectors._random_problem's parameters
        assert m <= compute_distinct_object_count(Area(side, side), n)
    assert any(len(vectors._random_problem(seed, 4, 8, 16).objects) > 0 for seed in range(4))


def test_R020_load_scenario_names_the_file(tmp_path):
    p = tmp_path / "s.json"
    p.write_text('{"format": "ostlab-scenario/1", "agents": 1, "objects": [], "objects": []}')
    with pytest.raises(InputError) as e:
        load_scenario(p)
    assert str(p) in e.value.one_line() and "objects" in e.value.one_line()


def test_R023_the_limit_is_one_thousand_digits_as_the_spec_says():
    """R023 names 1,000 digits: a 1,000-digit integer is read, a 1,001-digit one refused (the test
    states the number itself, so a changed constant cannot pass by moving the test along)."""
    assert parse_json_text("[" + "7" * 1000 + "]") == [int("7" * 1000)]
    with pytest.raises(InputError, match="1001 digits is too large"):
        parse_json_text("[" + "7" * 1001 + "]")
    with pytest.raises(InputError, match="at most 1000 digits"):
        parse_json_text('{"a": "x", "b": -' + "1" * 1001 + "}")


def test_R022_depth_with_a_limit_stops_at_limit_plus_one():
    assert get_json_depth(b"[" * 50 + b"]" * 50, limit=10) == 11
    assert get_json_depth(b"[" * 11 + b"]" * 11, limit=10) == 11 and get_json_depth(b"[" * 10 + b"]" * 10, limit=10) == 10
    assert get_json_depth(b"]]][[[[") == 4 and get_json_depth(b"") == 0  # unbalanced: the run of openers


def test_R022_the_limit_is_one_hundred_levels_as_the_spec_says():
    assert parse_json_text("[" * 100 + "]" * 100) == parse_json_text("[" * 100 + "]" * 100)
    with pytest.raises(InputError, match="nested more than 100 levels deep"):
        parse_json_text("{\"a\": " * 101 + "1" + "}" * 101)


def test_R025_type_names_are_json_words():
    from ostlab.spec.jsontext import get_json_type_name

    values = [None, True, False, 0, -3, 1.5, "s", [], (), {}]
    assert [get_json_type_name(v) for v in values] == ["null", "boolean", "boolean", "integer", "integer", "number",
                                                       "string", "array", "array", "object"]
    assert get_json_type_name({1}) == "set"  # not JSON: Python's own name


def test_R025_a_value_json_cannot_hold_is_shown_as_text_never_as_non_json():
    """``NaN`` is not JSON (R024): a non-finite float reaching a message is shown as Python's text."""
    assert get_json_text(float("nan")) == "nan" and get_json_text(float("inf")) == "inf"
    assert get_json_text([1, "é"]) == '[1, "é"]' and get_json_text("x" * 50) == '"' + "x" * 36 + "..."
