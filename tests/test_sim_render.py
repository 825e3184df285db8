"""The commands ``vfi-jax export-scene``, ``validate`` and ``render`` (``vfi_jax.sim.render``:
keyframes and video of a real plan)."""

from __future__ import annotations

import mujoco

from vfi_jax import cli
from vfi_jax.plan import save_plan


def test_validate_and_render_commands(flat, tmp_path, capsys):
    _, p = flat
    assert cli.main(["export-scene", "wall_walking", "-o", str(tmp_path / "ww.xml")]) == 0
    assert mujoco.MjModel.from_xml_path(str(tmp_path / "ww.xml")).nu == 18
    assert cli.main(["export-scene", "no_such_scenario", "-o", str(tmp_path / "x.xml")]) == 2
    assert not (tmp_path / "x.xml").exists()
    save_plan(p, tmp_path / "plan")
    assert cli.main(["validate", str(tmp_path / "plan"), "--no-physics", "--steps"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith(f"PASS {tmp_path / 'plan'}") and (tmp_path / "plan" / "validation.json").is_file()
    head = next(i for i, line in enumerate(out) if line.split()[:2] == ["step", "foot"])
    assert [int(line.split()[0]) for line in out[head + 1:head + 1 + len(p.witness_q)]] == list(range(len(p.witness_q)))
    q = p.q.copy()  # a joint past its limit in the last step: exit 1, and the step named
    q[-1, 7 + 4] = 3.0
    save_plan(type(p)(**{**{k: getattr(p, k) for k in p.ARRAYS}, "q": q}, meta=p.meta), tmp_path / "bad")
    assert cli.main(["validate", str(tmp_path / "bad"), "--no-physics", "-q"]) == 1
    last = len(p.witness_q) - 1
    assert "joint_limits" in (out := capsys.readouterr().out) and f"first failing step {last} (" in out, out
    assert cli.main(["validate", str(tmp_path / "missing")]) == 2
    assert cli.main(["render", str(tmp_path / "plan"), "--width", "161"]) == 2
    rc = cli.main(["render", str(tmp_path / "plan"), "--out", str(tmp_path / "r"), "--width", "160",
                   "--height", "120", "--speed", "40", "--fps", "10", "--overlay"])
    assert rc == 0
    from matplotlib.image import imread

    pngs = sorted((tmp_path / "r").glob("keyframe_*.png"))
    assert len(pngs) == len(p.witness_q) + 1
    for f in pngs:
        img = imread(f)
        assert img.shape[:2] == (120, 160) and img[..., :3].std() > 0.01  # not blank
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(tmp_path / "r" / "plan.mp4"))
    meta = reader.__next__()
    assert tuple(meta["size"]) == (160, 120)
    assert sum(1 for _ in reader) >= 2
