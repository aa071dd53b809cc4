"""``marsnav stress``: a disturbance swept over magnitudes, one campaign each, and its envelope
(:mod:`marsnav.verification.envelope`, :mod:`marsnav.verification.stress_cli`)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from marsnav import cli
from marsnav.cli import main
from marsnav.system.config import SystemConfig
from marsnav.verification import envelope as env_mod
from marsnav.verification import store
from marsnav.verification.envelope import (
    Envelope,
    EnvelopePoint,
    EnvelopeRow,
    certified_budget,
    disturbance_keys,
    first_breach,
    markdown_table,
    plot_envelope,
    point_dir_name,
    sorted_values,
    value_text,
)

VALUES = ("0.6", "0", "0.05")
"""Unsorted on purpose: the sweep sorts them."""
OPTIONS = ("--policies", "straight_line", "--fidelity", "F1", "--filter", "on", "--episodes", "100",
           "--seed", "3", "--workers", "1", "--no-progress", "--no-plots")
STRESS = ("stress", "--disturbance", "pose_bias_m", "--values", *VALUES, *OPTIONS)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, list[str]]:
    """``marsnav ARGV`` in-process: exit code, stdout, the non-empty stderr lines."""
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, [line for line in captured.err.splitlines() if line.strip()]


def results(folder: Path) -> dict:
    """A campaign's summary without its timings (the only part that differs between runs)."""
    return {k: v for k, v in json.loads((folder / "summary.json").read_text()).items() if k != "run"}


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("stress") / "sweep"
    assert main([*STRESS, "--out", str(out)]) == 0
    return out


# -- end to end ----------------------------------------------------------------------------------
def test_the_sweep_writes_a_campaign_per_magnitude_and_the_envelope(swept: Path) -> None:
    points = ["pose_bias_m=0", "pose_bias_m=0.05", "pose_bias_m=0.6"]
    assert sorted(p.name for p in swept.iterdir() if p.is_dir()) == points
    for name in points:
        assert (swept / name / "summary.json").is_file() and (swept / name / "table.md").is_file()
    assert (swept / "envelope.json").is_file() and (swept / "envelope.md").is_file()
    assert not (swept / "envelope.png").exists()  # --no-plots
    envelope = json.loads((swept / "envelope.json").read_text())
    assert envelope["disturbance"] == "pose_bias_m" and envelope["values"] == [0.0, 0.05, 0.6]
    assert envelope["campaigns"] == points and envelope["seed"] == 3 and envelope["episodes"] == 100
    assert envelope["command"] == ["marsnav", *STRESS, "--out", str(swept)]
    assert envelope["command_line"].startswith("marsnav stress --disturbance pose_bias_m --values 0.6 0 0.05")
    (row,) = envelope["rows"]
    assert row["key"] == "F1-straight_line-deployment" and [p["value"] for p in row["points"]] == [0.0, 0.05, 0.6]


@pytest.mark.parametrize("value", ["0.05", "0.6"])
def test_each_point_is_the_campaign_verify_runs_with_that_magnitude(swept: Path, value: str, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "bias.yaml"
    config.write_text(f"disturbance:\n  pose_bias_m: {value}\n")
    plain = tmp_path / "plain"
    code, _, err = run(capsys, "verify", *OPTIONS, "--config", str(config), "--out", str(plain))
    assert code == 0, err
    point = swept / f"pose_bias_m={value}"
    assert (point / "table.md").read_text() == (plain / "table.md").read_text()
    assert results(point) == results(plain)
    assert results(point)["campaign"]["config"]["disturbance"]["pose_bias_m"] == float(value)


def test_the_envelope_holds_each_points_counts_and_bounds(swept: Path) -> None:
    envelope = json.loads((swept / "envelope.json").read_text())
    for row in envelope["rows"]:
        for point, folder in zip(row["points"], envelope["campaigns"]):
            (summary,) = [r for r in results(swept / folder)["rows"] if r["key"] == row["key"]]
            n = summary["episodes"]
            assert point["episodes"] == n == 100
            assert point["footprint_breaches"] == summary["footprint_breaches"]
            assert point["footprint_breach_rate"] == summary["footprint_breaches"] / n
            assert point["footprint_breach_cp95_upper"] == summary["footprint_breach_cp95_upper"]
            assert point["collisions"] == summary["counts"]["collision"]
            assert point["collision_rate"] == summary["collision_rate"]
            assert point["collision_cp95_upper"] == summary["collision_cp95_upper"]
            assert point["success_rate"] == summary["success_rate"]
            assert point["success_wilson95"] == summary["success_wilson95"]
            assert point["time_over_f1_reference_mean"] == summary["time_over_f1_reference"]["mean"]


def test_the_envelope_marks_the_certified_budget_and_the_first_breach(swept: Path) -> None:
    envelope = json.loads((swept / "envelope.json").read_text())
    (row,) = envelope["rows"]
    assert envelope["budget_setting"] == "filter.pose_error_m"
    assert row["budget"] == SystemConfig().filter.pose_error_m == 0.05
    breached = [p["value"] for p in row["points"] if p["footprint_breaches"] > 0]
    assert row["first_breach"] == min(breached)
    # Within the budget the filter's margin holds the body clear; twelve times beyond, it does not.
    assert row["first_breach"] == 0.6
    table = (swept / "envelope.md").read_text()
    within = [line.rsplit("|", 2)[-2].strip() for line in table.splitlines()
              if line.startswith("| F1 ") and line.count("|") == 11]
    assert within == ["yes", "yes", "**no**"]  # 0 and 0.05 within the 0.05 m budget, 0.6 beyond
    assert "| 0.05 m | 0.6 |" in table


def test_an_envelope_figure_is_drawn(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    path = tmp_path / "envelope.png"
    plot_envelope(hand_built(), path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


def test_a_sweep_interrupted_resumes_to_the_same_envelope(swept: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str],
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C in the second magnitude's campaign: the first's stays finished, the command exits
    130 with one line, and ``--resume`` gives the uninterrupted sweep's envelope."""
    out = tmp_path / "sweep"
    write_shard, written = store.write_shard, []

    def interrupted_after_three(*args, **kwargs):  # a campaign: 3 shards (2 oracles, the row)
        if len(written) == 3:
            raise KeyboardInterrupt
        written.append(args[1])
        return write_shard(*args, **kwargs)

    monkeypatch.setattr(store, "write_shard", interrupted_after_three)
    code, _, err = run(capsys, *STRESS, "--out", str(out))
    assert code == 130
    assert err == [f"marsnav stress: interrupted by SIGINT; every worker has stopped; the finished magnitudes "
                   f"and shards are kept in {out}: run the same command with --resume to continue"]
    assert (out / "pose_bias_m=0" / "summary.json").is_file()
    assert not (out / "pose_bias_m=0.05" / "summary.json").exists() and not (out / "envelope.json").exists()
    monkeypatch.setattr(store, "write_shard", write_shard)
    code, _, err = run(capsys, *STRESS, "--out", str(out))  # without --resume: refused, nothing run
    assert code == 1 and len(err) == 1 and "pass --resume" in err[0]
    code, _, err = run(capsys, *STRESS, "--out", str(out), "--resume")
    assert code == 0, err
    resumed, reference = (json.loads((o / "envelope.json").read_text()) for o in (out, swept))
    for envelope in (resumed, reference):
        del envelope["command"], envelope["command_line"]
    assert resumed == reference


# -- the pure parts ------------------------------------------------------------------------------
def point(value: float, breaches: int, collisions: int = 0, n: int = 1000) -> EnvelopePoint:
    return EnvelopePoint(value=value, episodes=n, footprint_breaches=breaches, footprint_breach_rate=breaches / n,
                         footprint_breach_cp95_upper=min(1.0, (breaches + 3) / n), collisions=collisions,
                         collision_rate=collisions / n, collision_cp95_upper=min(1.0, (collisions + 3) / n),
                         success_rate=0.9, success_wilson95=(0.88, 0.92), time_over_f1_reference_mean=1.1)


def hand_built(key: str = "pose_bias_m") -> Envelope:
    values = (0.0, 0.05, 0.1, 0.2, 0.4)
    breaching = EnvelopeRow(key="F1-a-deployment", label="a + CBF", policy="a", fidelity="F1", filter="deployment",
                            budget=0.05, points=tuple(point(v, b, c) for v, b, c in
                                                        zip(values, (0, 0, 2, 0, 40), (0, 1, 5, 9, 80))))
    safe = EnvelopeRow(key="F1-b-deployment", label="b + CBF", policy="b", fidelity="F1", filter="deployment",
                       budget=None, points=tuple(point(v, 0) for v in values))
    return Envelope(disturbance=key, values=values, campaigns=tuple(point_dir_name(key, v) for v in values),
                    budget_setting="filter.pose_error_m", budget_note=env_mod.budget_note(key),
                    rows=(breaching, safe), seed=7, episodes=1000, command=("marsnav", "stress", "--values", "0 1"))


def test_the_first_breach_is_the_smallest_magnitude_with_a_breach() -> None:
    envelope = hand_built()
    assert envelope.rows[0].first_breach == 0.1  # not 0.05, where only a collision occurred
    assert envelope.rows[1].first_breach is None
    assert first_breach([point(0.3, 1), point(0.2, 0), point(0.1, 4)]) == 0.1
    assert first_breach([]) is None
    data = envelope.to_dict()
    assert [row["first_breach"] for row in data["rows"]] == [0.1, None]
    assert json.loads(json.dumps(data)) == data  # plain JSON: lists, numbers, strings, null
    assert data["command_line"] == "marsnav stress --values '0 1'"
    table = markdown_table(envelope)
    assert "| F1 a + CBF | 0.05 m | 0.1 |" in table and "| F1 b + CBF | none | none |" in table


def test_the_certified_budget_of_each_key() -> None:
    default = SystemConfig()
    assert certified_budget("pose_bias_m", default) == certified_budget("pose_noise_m", default) == 0.05
    noisy = default.replace(**{"disturbance.pose_noise_m": 0.02, "filter.pose_error_m": 0.08})
    assert certified_budget("pose_bias_m", noisy) == pytest.approx(0.06)  # the noise takes its share
    assert certified_budget("pose_bias_m", default.replace(**{"filter.mode": "assignment"})) == 0.0
    assert certified_budget("pose_bias_m", default.replace(**{"filter.mode": "none"})) is None
    assert certified_budget("pose_dropout", default) == 1.0  # the stale-pose hold: any rate
    assert env_mod.budget_text("pose_dropout", 1.0) == "every rate"
    assert env_mod.budget_text("pose_bias_m", 0.05) == "0.05 m" and env_mod.budget_text("pose_bias_m", None) == "none"
    assert certified_budget("pose_dropout", default.replace(**{"filter.mode": "none"})) is None
    for key in disturbance_keys():
        if key not in ("pose_bias_m", "pose_noise_m", "pose_dropout"):
            assert certified_budget(key, default) is None
            assert env_mod.budget_note(key).startswith("null: the configuration certifies no budget")


def test_values_are_sorted_named_exactly_and_refused_twice() -> None:
    assert sorted_values([0.6, 0, -0.0 + 0.05]) == (0.0, 0.05, 0.6)
    assert [value_text(v) for v in (0.0, -0.0, 0.05, 1e-05, 2.0, 0.1 + 0.2)] == [
        "0", "0", "0.05", "1e-05", "2", "0.30000000000000004"]
    for v in (0.1, 1 / 3, 7e-9, 99.99999999):
        assert float(value_text(v)) == v  # the folder name reads back as the magnitude
    with pytest.raises(ValueError, match="0.05 is given twice"):
        sorted_values([0.05, 0.1, 0.050])
    with pytest.raises(ValueError, match="given twice"):
        sorted_values([0.0, -0.0])
    with pytest.raises(ValueError, match="not a finite number"):
        sorted_values([float("nan")])
    assert disturbance_keys() == ("pose_noise_m", "pose_bias_m", "heading_noise_deg", "speed_scale_error",
                                  "turn_rate_scale_error", "command_latency_s", "pose_dropout",
                                  "wheel_friction_scale")


# -- hostile input -------------------------------------------------------------------------------
KEYS = ", ".join(disturbance_keys())


@pytest.mark.parametrize("argv, message", [
    (["--disturbance", "pose_bias", "--values", "0.1"],
     f"argument --disturbance: 'pose_bias' is not a disturbance setting; use one of {KEYS}"),
    (["--disturbance", "seed", "--values", "1"], "argument --disturbance: disturbance.seed seeds the disturbance draws"),
    (["--disturbance", "x" * 100_000, "--values", "1"], "is not a disturbance setting"),
    (["--disturbance", "pose_bias_m", "--values", "nan"], "argument --values: must be a finite number, got 'nan'"),
    (["--disturbance", "pose_bias_m", "--values", "1e999"], "argument --values: must be a finite number"),
    (["--disturbance", "pose_bias_m", "--values", "0.1", "abc"], "argument --values: must be a number, got 'abc'"),
    (["--disturbance", "pose_bias_m"], "the following arguments are required: --values"),
    (["--disturbance", "pose_bias_m", "--values", "--seed", "1"], "argument --values: expected at least one argument"),
    (["--values", "0.1"], "the following arguments are required: --disturbance"),
    (["--disturbance", "pose_bias_m", "--values", "0", "-0.5"],
     "--values -0.5: disturbance.pose_bias_m must be a finite number >= 0 and at most 100 (metres), got -0.5"),
    (["--disturbance", "pose_dropout", "--values", "0.5", "1"], "--values 1: disturbance.pose_dropout must be below 1"),
    (["--disturbance", "command_latency_s", "--values", "2"],
     "--values 2: disturbance.command_latency_s must be below env.dt_s = 1 s"),
    (["--disturbance", "disturbance.wheel_friction_scale", "--values", "0"],
     "--values 0: disturbance.wheel_friction_scale must be"),
    (["--disturbance", "pose_bias_m", "--values", "0.1", "0.2", "0.10"], "--values: 0.1 is given twice"),
    (["--disturbance", "pose_bias_m", "--values", *map(str, range(101))], "--values gives 101 magnitudes, more than 100"),
])
def test_a_bad_sweep_is_one_line_and_exit_2(argv: list[str], message: str, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "stress", *argv, "--policies", "straight_line", "--episodes", "5",
                            "--out", str(out))
    assert code == 2 and stdout == ""
    assert len(err) == 1 and err[0].startswith("marsnav stress: error: ") and message in err[0], err
    assert "Traceback" not in err[0] and len(err[0]) <= cli.MAX_LINE_CHARS
    assert not out.exists()  # refused before any work


def test_stress_without_scipy_names_the_extra(tmp_path: Path) -> None:
    program = ("import sys\nsys.modules['scipy'] = None\nfrom marsnav.cli import main\n"
               f"sys.exit(main(['stress', '--disturbance', 'pose_bias_m', '--values', '0', '--out', {str(tmp_path / 'o')!r}]))\n")
    done = subprocess.run([sys.executable, "-c", program], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, env={**os.environ, cli.DEBUG_ENV: "0"})
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.splitlines() == ["marsnav stress: needs scipy, which the slim install leaves out; install it "
                                        "with pip install 'marsnav[verify]'"]
