"""jaxpark.render: pictures (PNG), animations (GIF), learning curves and the CLI's errors.

Kept small for a loaded 2-core machine: one sampled perpendicular case file with two lots, one
short rollout of a constant policy (cheap sensors), a handful of GIF frames.
"""

import json
import math

import jax.numpy as jnp
import pytest

import jaxpark
from jaxpark import render

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def lot(tmp_path_factory):
    """``(case_file, cases, trajectory of cases[0])``."""
    d = tmp_path_factory.mktemp("render")
    path = d / "cases.json"
    jaxpark.save_cases(path, jaxpark.sample_cases("perpendicular", 2, seed=3))
    cases = jaxpark.load_cases(path)
    params = jaxpark.make_params(jaxpark.EnvConfig(n_rays=8, grid_size=2, lidar_noise=0.0, max_steps=25))
    traj = jaxpark.rollout(params, lambda obs: jnp.array([0.5, -0.4]) + 0.0 * obs[:2], cases[0], method="constant")
    assert len(traj) > 5
    return path, cases, traj


def _assert_png(path, min_bytes=5_000):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert len(data) > min_bytes


def test_render_cases_png(lot, tmp_path):
    _, cases, traj = lot
    out = tmp_path / "grid.png"
    assert render.render_cases(cases, [traj, None], out) == str(out)
    _assert_png(out, 20_000)
    from PIL import Image
    with Image.open(out) as im:
        assert im.width > im.height > 200  # two panels side by side


def test_cli_png_with_trajectory_csv(lot, tmp_path, capsys):
    path, cases, traj = lot
    csv = tmp_path / "traj.csv"
    traj.save_csv(csv)
    out = tmp_path / "one.png"
    assert render.main(["--cases", str(path), "--case", cases[0].name, "--trajectory", str(csv), "--out", str(out)]) == 0
    _assert_png(out)
    assert cases[0].name in capsys.readouterr().out  # per-case line with strict/loose


def test_cli_lots_only(lot, tmp_path):
    path, _, _ = lot
    out = tmp_path / "lots.png"
    assert render.main(["--cases", str(path), "--out", str(out)]) == 0
    _assert_png(out)


def test_animate_gif(lot, tmp_path):
    _, cases, traj = lot
    out = tmp_path / "episode.gif"
    render.animate(cases[0], traj, out, max_frames=8, dpi=50)
    data = out.read_bytes()
    assert data[:6] in (b"GIF89a", b"GIF87a")
    assert len(data) > 2_000
    from PIL import Image
    with Image.open(out) as im:
        assert im.n_frames > 1


def test_unknown_case_lists_available(lot, tmp_path, capsys):
    path, cases, _ = lot
    rc = render.main(["--cases", str(path), "--case", "nope-999", "--out", str(tmp_path / "x.png")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "nope-999" in err and cases[0].name in err and cases[1].name in err


def test_bad_arguments(lot, tmp_path):
    path, _, _ = lot
    with pytest.raises(SystemExit) as e:
        render.main(["--cases", str(path), "--out", str(tmp_path / "x.bmp")])
    assert e.value.code == 2
    with pytest.raises(SystemExit):
        render.main(["--cases", str(path), "--method", "sac", "--out", str(tmp_path / "x.png")])  # needs --policy
    with pytest.raises(SystemExit) as e:
        render.main(["--help"])
    assert e.value.code == 0


def test_learning_curves(tmp_path):
    run = tmp_path / "run_a"
    run.mkdir()
    rows = [{"step": 1000 * (i + 1), "wall_s": 30.0 * (i + 1), "strict_success": min(1.0, 0.1 * i),
             "loose_success": min(1.0, 0.15 * i), "collision_rate": 0.2, "return": -5.0 + i, "mean_steps": 300.0,
             "alpha": 0.2 * math.exp(-i), "losses": {"critic_loss": 1.0 / (i + 1)}} for i in range(6)]
    rows.append({"step": 7000, "wall_s": 210.0, "strict_success": 0.5, "alpha": float("nan")})  # DQN logs NaN alpha
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "curves.png"
    assert render.main(["--metrics", str(run / "metrics.jsonl"), "--out", str(out)]) == 0
    _assert_png(out, 20_000)
    records = render.read_metrics(run / "metrics.jsonl")
    assert records[0]["losses/critic_loss"] == 1.0


def test_cli_trajectory_directory(lot, tmp_path):
    """``--trajectory DIR`` reads ``python -m jaxpark.plan``'s output: DIR/NAME.csv + summary.json."""
    path, cases, traj = lot
    plans = tmp_path / "plans"
    plans.mkdir()
    traj.save_csv(plans / f"{cases[0].name}.csv")  # no file for cases[1]: drawn as a bare lot
    (plans / "summary.json").write_text(json.dumps({"method": "constant", "compile_s": 0.0, "cases": {
        cases[0].name: {"strict": False, "loose": False, "collision": True, "time_s": 0.01, "length_m": 1.0, "gear_shifts": 0}}}))
    out = tmp_path / "plans.png"
    with pytest.warns(UserWarning, match=cases[1].name):
        assert render.main(["--cases", str(path), "--trajectory", str(plans), "--out", str(out)]) == 0
    _assert_png(out)
