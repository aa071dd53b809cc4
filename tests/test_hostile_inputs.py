"""Hostile inputs at every boundary: each is refused by one line that names what was wrong.

Issue 22 ("enforced safety assumptions", "bounded work", "every input error is one line naming
the key"): configuration values that overflow, underflow or divide by zero downstream, settings
that can never run, YAML alias bombs and deep nesting, JSON read as JSON, paths that are not
files, policy names that would leave ``--out``, ``--out`` paths that cannot be used, rover logs
that are not logs, and campaigns too large to plan. Every probe runs the real command
(in-process through ``marsnav.cli.main``; as a process where a hang is the failure) and checks
the exit code, that stderr is exactly one line, what it names, and how long it took.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marsnav.cli import MAX_LINE_CHARS, main
from marsnav.env.config import QUOTE_LIMIT, ConfigError, EnvConfig, quote
from marsnav.env.scenario import check_feasible, sample_scenarios
from marsnav.system import SystemConfig
from marsnav.system.config import RANGES
from marsnav.system.derived import MAX_EPISODE_CYCLES
from marsnav.system.io import load_config, parse_config_text
from marsnav.system.reading import MAX_CONFIG_BYTES, MAX_NESTING
from marsnav.telemetry.log import read_log
from marsnav.verification.backends import MAX_WORKERS
from marsnav.verification.spec import MAX_EPISODES, MAX_SHARDS, CampaignSpec, PolicySpec, Row

ROOT = Path(__file__).resolve().parents[1]
PROMPT_S = 5.0
"""How soon a refusal of unbounded work must come: the defects took a minute or more (and grew
without bound); the refusals take milliseconds, so this leaves room for a loaded machine."""
LONG_NAME = "a" * 300  # one path component longer than any file system takes (255 bytes)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, list[str]]:
    """``marsnav ARGV`` in-process: exit code, stdout, the non-empty stderr lines."""
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, [line for line in captured.err.splitlines() if line.strip()]


def config_show(capsys: pytest.CaptureFixture[str], path: Path) -> tuple[int, str, list[str]]:
    return run(capsys, "config", "show", "--config", str(path))


def one_config_error(code: int, err: list[str], key: str) -> str:
    """The one stderr line of a configuration error naming ``key`` (exit 2)."""
    assert code == 2, err
    assert len(err) == 1, err
    assert err[0].startswith(f"marsnav config: configuration error: {key} "), err
    assert "unexpected" not in err[0] and "please report" not in err[0]
    assert len(err[0]) < 1000
    return err[0]


# -- numbers that broke the arithmetic downstream --------------------------------------------------
@pytest.mark.parametrize("name, text, key, words", [
    ("digits.yaml", "env: {speed_m_s: 1" + "0" * 400 + "}\n", "env.speed_m_s", "an integer of 401 digits"),
    ("digits.json", '{"env": {"speed_m_s": 1' + "0" * 400 + "}}", "env.speed_m_s", "an integer of 401 digits"),
    ("huge.yaml", "env: {speed_m_s: 1" + "0" * 5000 + "}\n", "env.speed_m_s", "an integer of 5001 digits"),
    ("huge.json", '{"env": {"num_boulders": 1' + "0" * 5000 + "}}", "env.num_boulders", "5001 digits"),
    ("e308.yaml", "env: {speed_m_s: 1.0e+308}\n", "env.speed_m_s", "at most 100"),
    ("e308.json", '{"env": {"map_size_m": 1e308}}', "env.map_size_m", "at most 10000"),
    ("inf.json", '{"env": {"dt_s": 1e400}}', "env.dt_s", "got inf"),
    ("nan.yaml", "filter: {pose_error_m: .nan}\n", "filter.pose_error_m", "got nan"),
    ("turn.yaml", "rover: {max_turn_rate_deg_s: 1.0e-323}\n", "rover.max_turn_rate_deg_s",
     f"more than {MAX_EPISODE_CYCLES}"),
    ("turn.json", '{"rover": {"max_turn_rate_deg_s": 1e-5}}', "rover.max_turn_rate_deg_s", "F1's time limit"),
    ("radius.yaml", "env: {boulder_radius_m: 1.0e-300, clearance_m: 0}\n", "env.boulder_radius_m",
     "F1's time limit"),
    ("dt.yaml", "env: {dt_s: 1.0e-300}\n", "env.dt_s", "at least 0.001"),
    ("steps.yaml", "env: {max_steps: 100000000000}\n", "env.max_steps", "at most 100000"),
    ("accel.yaml", "rover: {max_angular_acceleration_deg_s2: 1.0e+308}\n", "rover.max_angular_acceleration_deg_s2",
     "at most 100000"),
    ("footprint.yaml", "filter: {footprint_m: 1.0e+308}\n", "filter.footprint_m", "at most 100"),
])
def test_numbers_that_would_overflow_underflow_or_divide_by_zero_name_the_key(
        name: str, text: str, key: str, words: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / name
    path.write_text(text)
    line = one_config_error(*config_show(capsys, path)[::2], key)
    assert words in line, line


@settings(max_examples=300)
@given(key=st.sampled_from(sorted(RANGES)),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(),
                       st.integers(min_value=10**300, max_value=10**400), st.booleans(), st.text(max_size=5),
                       st.lists(st.integers(), max_size=3)))
def test_any_value_of_any_numeric_setting_is_accepted_or_refused_naming_a_key(key: str, value: object) -> None:
    """The boundary, as a property: whatever a file gives a numeric setting, the configuration
    either builds (and then every derived number is finite) or is a ConfigError naming a key;
    never an OverflowError, ZeroDivisionError or any other exception. A value outside the
    setting's range names that very key."""
    section, _, name = key.partition(".")
    try:
        config = SystemConfig.from_dict({section: {name: value}})
    except ConfigError as error:
        assert error.key.partition(".")[0] in ("env", "rover", "filter", "disturbance"), error
        bound = RANGES[key]
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        in_range = number and (bound.low < value if bound.open_low else bound.low <= value) and value <= bound.high
        if not in_range:  # not a number, nan, inf, or outside the range: the setting's own check
            assert error.key == key, error
        return
    derived = config.derived.to_dict()
    numbers = [v for v in _leaves(derived) if isinstance(v, (int, float)) and not isinstance(v, bool)]
    assert all(math.isfinite(v) for v in numbers), derived
    assert config.derived.f1_max_cycles <= MAX_EPISODE_CYCLES


def _leaves(data: object) -> list[object]:
    if isinstance(data, dict):
        return [leaf for value in data.values() for leaf in _leaves(value)]
    return [data]


def test_every_numeric_setting_has_a_documented_range() -> None:
    import dataclasses

    from marsnav.system.config import SECTIONS

    numeric = {f"{section}.{f.name}" for section, kind in SECTIONS.items() for f in dataclasses.fields(kind)
               if isinstance(getattr(kind(), f.name), (int, float)) and not isinstance(getattr(kind(), f.name), bool)}
    assert numeric == set(RANGES)
    for key, bound in RANGES.items():
        assert bound.low <= SystemConfig().flat()[key] <= bound.high, key
        assert bound.why, key


# -- settings that can never run -------------------------------------------------------------------
@pytest.mark.parametrize("text, key, words", [
    ("env: {num_boulders: 0}", "env.num_boulders", "integer >= 1"),
    ("env: {num_boulders: 500}", "env.num_boulders", "at most 100"),
    ("env: {num_boulders: 50}", "env.num_boulders", "no packing fits them"),
    ("env: {num_boulders: 21}", "env.num_boulders", "no packing fits them"),
    ("env: {map_size_m: 2.5}", "env.map_size_m", "leaves the placement rules no room"),
    ("env: {map_size_m: 12}", "env.map_size_m", "no packing fits them"),
    ("env: {min_target_distance_m: 40}", "env.min_target_distance_m", "no target can be placed"),
    ("env: {min_boulder_separation_m: 20}", "env.min_boulder_separation_m", "no packing fits them"),
])
def test_settings_no_run_can_use_are_refused_by_config_show_and_by_every_command(
        text: str, key: str, words: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text + "\n")
    started = time.perf_counter()
    line = one_config_error(*config_show(capsys, path)[::2], key)
    assert time.perf_counter() - started < 10
    assert words in line, line
    # the same refusal where the configuration would have run, before any work or output
    code, _, err = run(capsys, "verify", "--policies", "straight_line", "--episodes", "5", "--config", str(path),
                       "--out", str(tmp_path / "campaign"), "--no-progress")
    assert code == 2 and len(err) == 1 and err[0].startswith(f"marsnav verify: configuration error: {key} "), err
    assert not (tmp_path / "campaign").exists()


def test_the_placement_bound_is_the_packing_proof_and_no_more() -> None:
    """The configuration refuses what the packing bound proves impossible (21 boulders on the
    default map, counting the start and the target among the separated points) and nothing it
    does not: 20 pass, as does a configuration whose scenarios only explicit worlds can satisfy
    (the sampler's own error covers that case, naming its budget)."""
    rules = EnvConfig()
    SystemConfig.from_dict({"env": {"num_boulders": 20}})
    check_feasible(rules.replace(num_boulders=20))
    # a target nearer the start than the separation is not one of the separated points
    SystemConfig.from_dict({"env": {"num_boulders": 21, "min_target_distance_m": 6.0}})
    for config in ({"env": {"num_boulders": 21}}, {"env": {"num_boulders": 22, "min_target_distance_m": 6.0}}):
        with pytest.raises(ConfigError, match="env.num_boulders .* no packing fits them"):
            SystemConfig.from_dict(config)
    with pytest.raises(ValueError, match="no packing fits them"):
        check_feasible(rules.replace(num_boulders=21))
    wide = SystemConfig.from_dict({"env": {"boulder_radius_m": 2.2, "min_boulder_separation_m": 12.0}})
    with pytest.raises(ValueError, match="could not place 6 boulders"):
        sample_scenarios(np.random.default_rng(0), 4, wide.env.replace(max_placement_restarts=2))


# -- YAML and JSON --------------------------------------------------------------------------------
def _alias_bomb(levels: int) -> str:
    anchors = ['&a ["xxxxxxxx","xxxxxxxx","xxxxxxxx","xxxxxxxx","xxxxxxxx","xxxxxxxx","xxxxxxxx","xxxxxxxx","xxxxxxxx"]']
    for i in range(1, levels):
        anchors.append(f"&{chr(97 + i)} [" + ",".join([f"*{chr(96 + i)}"] * 9) + "]")
    return "env:\n  speed_m_s: [" + ", ".join(anchors) + "]\n"


@pytest.mark.parametrize("levels", [6, 9])
def test_a_yaml_alias_bomb_is_refused_within_a_second(levels: int, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """Nine levels of nine aliases: under 400 bytes that expand to 9⁹ strings; the refusal
    takes as long as reading the file (it took over a minute, and six levels printed a 5.8 MB
    error line)."""
    path = tmp_path / "bomb.yaml"
    path.write_text(_alias_bomb(levels))
    assert path.stat().st_size < 1024
    started = time.perf_counter()
    line = one_config_error(*config_show(capsys, path)[::2], "env.speed_m_s")
    assert time.perf_counter() - started < PROMPT_S
    assert "uses the YAML alias *a (line 2)" in line and "no anchors or aliases" in line


def test_a_plain_anchor_and_alias_is_refused_too(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"^filter.gamma uses the YAML alias \*g"):
        parse_config_text("rover: {min_speed_fraction: &g 0.5}\nfilter: {gamma: *g}\n", "f.yaml")


@pytest.mark.parametrize("name, text, key, words", [
    ("list_key.yaml", "? [1, 2]\n: 3\n", "list_key.yaml", "has a key that is not a name: a sequence (line 1)"),
    ("map_key.yaml", "env: {? {a: 1} : 2}\n", "env", "has a key that is not a name: a mapping"),
    ("int_key.yaml", "env:\n  1: 2\n", "env", "has a key that is not a name: 1 (line 2)"),
    ("null_key.yaml", "~: 1\n", "null_key.yaml", "has a key that is not a name: None"),
    ("twice.yaml", "env:\n  speed_m_s: 0.3\n  speed_m_s: 0.4\n", "env.speed_m_s", "is given twice (line 3)"),
    ("twice.json", '{"env": {"speed_m_s": 0.3, "speed_m_s": 0.4}}', "env.speed_m_s", "is given twice"),
    ("sections.json", '{"env": {}, "env": {}}', "env", "is given twice"),
    ("deep.yaml", "env: " + "[" * 20000 + "]" * 20000 + "\n", "env", f"nests deeper than {MAX_NESTING}"),
    ("deep_map.yaml", "env: " + "{a: " * 5000 + "1" + "}" * 5000 + "\n", "env.a.a.a.a.a.a", "nests deeper"),
    ("deep.json", '{"env": ' + "[" * 20000 + "]" * 20000 + "}", "deep.json", "nests deeper"),
    ("deep_map.json", '{"env": ' + '{"a": ' * 20 + "1" + "}" * 20 + "}", "env.a.a.a.a.a.a.a", "nests deeper"),
    ("broken.json", '{"env": {"speed_m_s": 0.3', "broken.json", "is not valid JSON at line 1, column 26"),
    ("broken.yaml", "env: {speed_m_s: 0.3\n", "broken.yaml", "is not valid YAML at line 2"),
    ("yaml.json", "env: {speed_m_s: 0.3}\n", "yaml.json", "is not valid JSON"),
    ("binary.yaml", None, "binary.yaml", "is not a UTF-8 text file"),
    ("large.yaml", "#" * (MAX_CONFIG_BYTES + 1), "large.yaml", f"a configuration file is at most {MAX_CONFIG_BYTES}"),
    ("long_value.yaml", "filter: {mode: " + "m" * 60_000 + "}\n", "filter.mode", "must be one of"),
])
def test_a_bad_file_is_one_short_line_naming_the_key(name: str, text: str | None, key: str, words: str,
                                                    tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / name
    if text is None:
        path.write_bytes(b"env: {speed_m_s: \xff\xfe}\n")
    else:
        path.write_text(text)
    code, _, err = config_show(capsys, path)
    line = one_config_error(code, err, str(path) if key == name else key)
    assert words in line, line
    assert len(line) < 2 * QUOTE_LIMIT + 300  # the user's text is quoted, never copied whole


def test_a_key_of_sixty_thousand_characters_is_quoted_clipped(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "long_key.json"
    path.write_text('{"env": {"' + "k" * 60_000 + '": 1}}')
    code, _, err = config_show(capsys, path)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("marsnav config: configuration error: env.kkkk") and "[60004 characters]" in err[0]
    assert "is not a setting of env" in err[0] and len(err[0]) < 2 * QUOTE_LIMIT + 300


def test_json_is_read_as_json_and_yaml_takes_exponents_without_a_dot(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """``4e-1`` is a number in JSON (PyYAML's YAML 1.1 read it as a string), and in the YAML the
    project reads (as in YAML 1.2)."""
    for name, text in (("c.json", '{"env": {"speed_m_s": 4e-1}, "rover": {"max_turn_rate_deg_s": 1.5E1}}'),
                       ("c.yaml", "env: {speed_m_s: 4e-1}\nrover: {max_turn_rate_deg_s: 1.5E+1}\n")):
        path = tmp_path / name
        path.write_text(text)
        code, out, err = config_show(capsys, path)
        assert code == 0 and err == [], err
        shown = json.loads(out)["config"]
        assert shown["env"]["speed_m_s"] == 0.4 and shown["rover"]["max_turn_rate_deg_s"] == 15.0
    assert load_config(tmp_path / "c.json") == load_config(tmp_path / "c.yaml")


def test_an_error_quotes_at_most_a_few_hundred_characters_in_bounded_time() -> None:
    nested: list = ["x" * 10] * 9
    for _ in range(12):  # 9^13 leaves: rendering it would never end
        nested = [nested] * 9
    started = time.perf_counter()
    for value in (nested, "y" * 10**6, 10**5000, {str(i): i for i in range(10**5)}, b"z" * 10**6):
        assert len(quote(value)) <= QUOTE_LIMIT + 40
    assert time.perf_counter() - started < PROMPT_S
    assert quote("short") == "'short'" and quote(0.5) == "0.5"


# -- paths that are not configuration files --------------------------------------------------------
def test_a_config_path_that_is_not_a_regular_file_is_called_what_it_is(tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "a_folder"
    folder.mkdir()
    code, _, err = config_show(capsys, folder)
    assert code == 1 and err == [f"marsnav config: error: configuration file {folder} is a directory, not a "
                                 "regular file; give a YAML or JSON file"]
    code, _, err = config_show(capsys, Path("/dev/zero"))  # would never end if it were read
    assert code == 1 and len(err) == 1 and "/dev/zero is a character device" in err[0]
    code, _, err = config_show(capsys, tmp_path / "missing.yaml")
    assert code == 1 and len(err) == 1 and "missing.yaml does not exist" in err[0]
    code, _, err = config_show(capsys, tmp_path / LONG_NAME)
    assert code == 1 and len(err) == 1 and "cannot be read (File name too long)" in err[0]
    assert "Errno" not in err[0] and len(err[0]) < 600


def test_a_fifo_given_as_config_is_never_opened(tmp_path: Path) -> None:
    """Opening a FIFO for reading blocks until a writer comes: a process with a timeout, and
    afterwards no reader is left (a non-blocking writer finds none)."""
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    done = subprocess.run([sys.executable, "-m", "marsnav.cli", "config", "show", "--config", str(fifo)],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 1
    assert done.stderr.splitlines() == [f"marsnav config: error: configuration file {fifo} is a FIFO (named "
                                        "pipe), not a regular file; give a YAML or JSON file"]
    with pytest.raises(OSError):  # ENXIO: nobody has it open for reading
        os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)


# -- --out -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["verify", "--policies", "straight_line", "--episodes", "5", "--no-progress", "--out", "{long}"],
    ["verify", "--policies", "straight_line", "--episodes", "5", "--no-progress", "--out", "{long}/campaign"],
    ["sim", "--policy", "straight", "--out", "{long}"],
    ["world", "--out", "{long}.sdf"],
    ["world", "--out", "{long}/w.sdf"],
    ["evaluate", "--policy", "p.npz", "--out", "{long}.json"],
    ["plot", "{log}", "--out", "{long}"],
    ["analyze", "heading", "--out", "{long}"],
    ["analyze", "f1-cost", "--out", "{long}"],
    ["report", "--out", "{long}.md"],
    ["demo", "--out", "{long}"],
])
def test_an_out_path_with_a_name_too_long_names_out(argv: list[str], tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    log = _log(tmp_path / "run" / "log.txt")
    argv = [a.format(long=tmp_path / LONG_NAME, log=log) for a in argv]
    code, _, err = run(capsys, *argv)
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith(f"marsnav {argv[0]}: error: ") and "--out" in err[0], err
    assert " bytes, more than a file system takes (255)" in err[0], err
    assert "Errno" not in err[0] and len(err[0]) < 800
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_an_out_path_that_is_a_fifo_or_under_a_file_names_out(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    code, _, err = run(capsys, "world", "--out", str(fifo))
    assert code == 2 and err == [f"marsnav world: error: --out {fifo} is a FIFO (named pipe), not a file; give a file name"]
    code, _, err = run(capsys, "sim", "--policy", "straight", "--out", str(fifo))
    assert code == 2 and len(err) == 1 and f"--out {fifo} is a FIFO (named pipe), not a folder" in err[0]
    code, _, err = run(capsys, "verify", "--policies", "straight_line", "--episodes", "5", "--out",
                       str(a_file / "campaign"))
    assert code == 2 and len(err) == 1 and "--out" in err[0] and "a part of it is a file" in err[0], err
    assert a_file.read_text() == "keep me"


# -- campaigns: bounded work, names that stay inside --out -------------------------------------------
def test_an_evaluation_too_large_to_hold_is_refused_at_once(capsys: pytest.CaptureFixture[str]) -> None:
    """``evaluate --episodes 10**12`` ended in "unexpected MemoryError": it runs one batch."""
    from marsnav.policy.evaluate_cli import MAX_EPISODES as EVALUATE_MAX

    started = time.perf_counter()
    code, _, err = run(capsys, "evaluate", "--policy", str(ROOT / "models" / "ppo_cbf.npz"),
                       "--episodes", str(10**12))
    assert time.perf_counter() - started < PROMPT_S
    assert code == 2 and len(err) == 1, err
    assert f"argument --episodes: must be at most {EVALUATE_MAX:,}" in err[0] and "marsnav verify" in err[0]


def test_a_campaign_too_large_to_hold_is_refused_at_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--episodes 10**12`` planned every shard up front (3 GB after 40 s and growing)."""
    started = time.perf_counter()
    code, _, err = run(capsys, "verify", "--policies", "straight_line", "--episodes", str(10**12),
                       "--out", str(tmp_path / "c"))
    assert time.perf_counter() - started < PROMPT_S
    assert code == 2 and len(err) == 1, err
    assert f"argument --episodes: must be at most {MAX_EPISODES:,}" in err[0] and str(10**12) in err[0]
    assert not (tmp_path / "c").exists()
    # one past the bound is refused, the bound itself is a campaign that plans in no time
    code, _, err = run(capsys, "verify", "--episodes", str(MAX_EPISODES + 1), "--out", str(tmp_path / "c"))
    assert code == 2 and "--episodes" in err[0]
    rows = tuple(Row(PolicySpec("straight_line"), f, k) for f in ("F0", "F1") for k in ("off", "deployment"))
    started = time.perf_counter()
    spec = CampaignSpec(rows=rows, episodes=MAX_EPISODES, seed=0)
    plan = spec.shards((2.5,))
    assert len(plan) == 2 * 1000 + 4 * 1000 and plan[-1].hi == MAX_EPISODES
    assert len(plan.of_row(rows[3])) == 1000 and plan.oracle(2.5)[0].oracle_radius_m == 2.5
    assert time.perf_counter() - started < PROMPT_S
    with pytest.raises(ValueError, match="episodes must be at most"):
        CampaignSpec(rows=rows, episodes=MAX_EPISODES + 1, seed=0)
    with pytest.raises(ValueError, match=f"more than {MAX_SHARDS:,}"):
        CampaignSpec(rows=rows, episodes=MAX_EPISODES, seed=0, shard_sizes={"F0": 100, "F1": 100})
    # a process per worker: --workers 100000 would start one per shard in flight
    code, _, err = run(capsys, "verify", "--workers", "100000", "--out", str(tmp_path / "c"))
    assert code == 2 and len(err) == 1 and f"argument --workers: must be at most {MAX_WORKERS}" in err[0], err
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("name", ["../evil", "a/b", "/abs", ".hidden", "", "x" * 65, "a\\b", "a b"])
def test_a_policy_name_that_could_leave_out_is_refused(name: str, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "m.npz"
    shutil.copyfile(ROOT / "models" / "ppo_cbf.npz", model)
    shutil.copyfile(ROOT / "models" / "ppo_cbf.json", tmp_path / "m.json")
    out = tmp_path / "deep" / "campaign"
    code, _, err = run(capsys, "verify", "--policies", f"{name}={model}", "--episodes", "5", "--no-progress",
                       "--out", str(out))
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("marsnav verify: error: --policies ") and "is not a name" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "m.npz"]  # nothing written anywhere
    with pytest.raises(ValueError, match="is not a name"):
        PolicySpec(name)


def test_the_store_writes_no_path_outside_the_campaign_folder(tmp_path: Path) -> None:
    from marsnav.verification import store
    from marsnav.verification.spec import Shard

    row = Row(PolicySpec("ok"), "F0", "off")
    object.__setattr__(row.policy, "name", "../../escape")  # past the spec's own check
    with pytest.raises(ValueError, match="is not a plain file name"):
        store.shard_path(tmp_path, Shard(row, 0, 10))


def test_a_policy_file_nested_100k_deep_is_one_line_naming_the_file(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "m.npz"
    shutil.copyfile(ROOT / "models" / "ppo_cbf.npz", model)
    (tmp_path / "m.json").write_text("[" * 100_000 + "]" * 100_000)
    code, _, err = run(capsys, "evaluate", "--policy", str(model), "--episodes", "2")
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith(f"marsnav evaluate: error: {tmp_path / 'm.json'} is not policy metadata"), err
    assert "unexpected" not in err[0] and "Recursion" not in err[0]


# -- marsnav plot: the file and the line ---------------------------------------------------------------
def _log(path: Path, rows: int = 4) -> Path:
    from marsnav.telemetry.log import RoverLogWriter, StepRecord

    with RoverLogWriter(path) as writer:
        for t in range(rows):
            writer.write(StepRecord.of_cycle(t, np.array([2.0 + t, 3.0]), 0.0, np.array([1.0, 0.0]),
                                             np.array([0.5, 0.0]), np.array([1.0, 0.0]), 4.0,
                                             np.array([20.0, 20.0]), 0.5, 0.0, False))
    return path


@pytest.mark.parametrize("case, words", [
    ("binary", "log.txt:3: not UTF-8 text"),
    ("columns", "log.txt:3: expected 16 columns"),
    ("garbage", "log.txt:3: column x_m is not a number: 'xxx"),
    ("long_line", "log.txt:3: the line is longer than 65536 bytes"),
    ("summary_list", "summary.json: must be a JSON object, got list"),
    ("summary_config", "summary.json: config: env.speed_m_s must be"),
    ("summary_scenario", "summary.json: scenario: must be an object with rover, target and boulders"),
    ("summary_bytes", "summary.json: not UTF-8 text"),
    ("directory", "rover log {log} is a directory"),
])
def test_plot_names_the_bad_file_and_line(case: str, words: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    log = _log(tmp_path / "run" / "log.txt")
    summary = log.parent / "summary.json"
    bad_row = {"binary": b"\xff\xfe 1 2\n", "columns": b"1 2 3\n",
               "garbage": b" ".join([b"1.0", b"x" * 10_000] + [b"1.0"] * 14) + b"\n",
               "long_line": b"1" * 100_000 + b"\n"}
    if case in bad_row:  # line 3, after two header lines
        log.write_bytes(b"# one\n# two\n" + bad_row[case])
    elif case == "summary_list":
        summary.write_text("[1, 2]")
    elif case == "summary_config":
        summary.write_text(json.dumps({"config": {"env": {"speed_m_s": -1}}}))
    elif case == "summary_scenario":
        summary.write_text(json.dumps({"scenario": [1]}))
    elif case == "summary_bytes":
        summary.write_bytes(b"\xff{}")
    else:
        log.unlink()
        log.mkdir()
    code, _, err = run(capsys, "plot", str(log), "--out", str(tmp_path / "plots"))
    assert code == 1 and len(err) == 1, err
    assert words.format(log=log) in err[0], err
    assert "unexpected" not in err[0] and len(err[0]) < 800
    assert not (tmp_path / "plots").exists() or list((tmp_path / "plots").iterdir()) == []


def test_plot_of_a_fifo_is_refused_without_opening_it(tmp_path: Path) -> None:
    fifo = tmp_path / "log.txt"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="is a FIFO"):
        read_log(fifo)
    done = subprocess.run([sys.executable, "-m", "marsnav.cli", "plot", str(fifo)], capture_output=True,
                          text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 1 and done.stderr.splitlines() == [
        f"marsnav plot: error: rover log {fifo} is a FIFO (named pipe); give the TXT log motion_command wrote"]


def test_an_error_line_is_never_longer_than_the_cap(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The backstop behind :func:`quote`: even an argparse error that echoes a megabyte is one
    short line."""
    code, _, err = run(capsys, "verify", "--fidelity", "F" * 1_000_000, "--out", str(tmp_path / "c"))
    assert code == 2 and len(err) == 1 and len(err[0]) <= MAX_LINE_CHARS + 80
    code, _, err = run(capsys, "verify", "--policies", "p" * 1_000_000, "--out", str(tmp_path / "c"))
    assert code == 2 and len(err) == 1 and len(err[0]) < 1000 and "unknown policy" in err[0]
