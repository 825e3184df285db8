"""Scenario files: every built-in scenario loads, starts with its feet on surfaces and has
guides on surfaces; the start draws are reproducible; bad files give ConfigErrors that
name the file and key."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from vfi_jax import config as cfg
from vfi_jax import posture as pm
from vfi_jax import scenario as scm
from vfi_jax.config import scenario as scfg
from vfi_jax.environment import boundary_planes
from vfi_jax.robot import forward_kinematics

EXPECTED = {"flat_ground", "chimney_walking", "wall_walking", "chimney_climbing", "stepping_stones", "gap_crossing",
            "dead_end", "paper_chimney_walking", "paper_wall_walking", "paper_chimney_climbing",
            "paper_stepping_stones"}


def _on_a_surface(sc, p, radius, tol):
    """Whether foot centre p (3,) rests on some patch: one radius off its plane (± tol),
    inside its boundary."""
    for s in sc.surfaces:
        d = (p - s.vertices[0]) @ s.normal - radius
        c = p - (d + radius) * s.normal
        bn, bp = boundary_planes(s)
        if abs(d) <= tol and np.all(np.einsum("kj,kj->k", bn, c - bp) <= 1e-9):
            return True
    return False


def test_builtin_list():
    assert set(scfg.builtin_scenarios()) == EXPECTED


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_builtin_scenario_is_consistent(name):
    sc = scfg.load_scenario(name)
    assert sc.name == name and sc.description
    r = float(sc.robot.foot_radius[0])
    for seed in range(5):
        q = scm.start_configuration(sc, seed)
        st = scm.start_stance(sc, q)
        feet = np.asarray(forward_kinematics(sc.robot, q).feet)
        np.testing.assert_allclose(np.asarray(st.feet), feet, atol=sc.params.contact_height)
        assert all(_on_a_surface(sc, p, r, sc.params.contact_height) for p in feet)
    # every generated (or given) foot waypoint lies on a patch, one radius off it
    nf = np.asarray(sc.guide.n_feet_waypoints)
    for f in range(6):
        for p in np.asarray(sc.guide.feet[f])[: nf[f]]:
            assert _on_a_surface(sc, p, r, 1e-9), (name, f, p)


@pytest.mark.parametrize("name", ["paper_chimney_walking", "paper_wall_walking", "paper_chimney_climbing",
                                  "paper_stepping_stones"])
def test_paper_sized_scenarios_guide_the_torso_in_steps(name):
    """The paper's method fails every call on a long guide segment (docs/scenarios.md,
    "Paper-sized scenarios"): each torso segment of a paper_* scenario is at most 0.2 m,
    and the goal is the guide's end."""
    from vfi_jax.experiment import PAPER_SCENARIOS

    assert name in PAPER_SCENARIOS
    sc = scfg.load_scenario(name)
    torso = np.asarray(sc.guide.torso)[: int(sc.guide.n_torso_waypoints)]
    assert len(torso) >= 3 and np.max(np.linalg.norm(np.diff(torso, axis=0), axis=1)) <= 0.2 + 1e-9
    np.testing.assert_allclose(torso[-1], sc.goal, atol=1e-9)


def test_start_draws_are_reproducible():
    sc = scfg.load_scenario("flat_ground")
    a, b, c = (scm.start_configuration(sc, s) for s in (3, 3, 4))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    draws = np.stack([scm.start_configuration(sc, s)[4:6] for s in range(400)])
    # xy ~ N(0, std²): the sample std within 15 % of the configured one
    assert abs(draws.std() / sc.start_std_xy - 1) < 0.15


def test_wall_walking_guides_left_feet_onto_the_wall():
    sc = scfg.load_scenario("wall_walking")
    wall = sc.surface_names.index("wall")
    end = np.asarray(sc.guide.feet[0])[int(sc.guide.n_feet_waypoints[0]) - 1]
    s = sc.surfaces[wall]
    assert abs((end - s.vertices[0]) @ s.normal - float(sc.robot.foot_radius[0])) < 1e-9


def test_generated_foot_guides_climb_with_the_torso():
    # chimney_climbing's torso guide rises 0.3 m: every foot's last waypoint is on a wall,
    # at the goal torso height plus the foot's home height below the torso (not on the floor)
    sc = scfg.load_scenario("chimney_climbing")
    torso_end = np.asarray(sc.guide.torso)[int(sc.guide.n_torso_waypoints) - 1]
    home_dz = float(scfg._home_feet(sc.robot)[0, 2])
    walls = [sc.surface_names.index(n) for n in ("wall_left", "wall_right")]
    for f in range(6):
        end = np.asarray(sc.guide.feet[f])[int(sc.guide.n_feet_waypoints[f]) - 1]
        gaps = [abs((end - sc.surfaces[w].vertices[0]) @ sc.surfaces[w].normal - float(sc.robot.foot_radius[f]))
                for w in walls]
        assert min(gaps) < 1e-9, (f, end)
        assert end[2] == pytest.approx(torso_end[2] + home_dz, abs=1e-9)


def _inside_by(sc, p, radius):
    """How far (m) the contact point of foot centre p lies inside its patch's boundary."""
    _, k = scm.foot_on_nearest_surface(p, sc.surfaces, radius)
    s = sc.surfaces[k]
    bn, bp = boundary_planes(s)
    return -np.max(np.einsum("kj,kj->k", bn, p - radius * s.normal - bp))


def test_patch_margin_keeps_generated_foot_waypoints_inside_their_patches(tmp_path):
    # chimney_walking's generated guides run along the bottom edge of the walls and end at
    # floor_end's edge; with guide.patch_margin m every generated waypoint lies ≥ m inside
    d = yaml.safe_load(scfg._resolve("chimney_walking", "scenarios").read_text())
    d["guide"].pop("patch_margin", None)  # the scenario's own is 0.03
    plain = scfg.load_scenario(_write(tmp_path, d, "plain.yaml"))
    d["guide"]["patch_margin"] = 0.03
    inset = scfg.load_scenario(_write(tmp_path, d, "inset.yaml"))
    r = float(plain.robot.foot_radius[0])
    nf = np.asarray(plain.guide.n_feet_waypoints)
    margins = {name: np.array([_inside_by(sc, p, r) for f in range(6) for p in np.asarray(sc.guide.feet[f])[: nf[f]]])
               for name, sc in (("plain", plain), ("inset", inset))}
    assert margins["plain"].min() < 0.01  # the test can fail: without the margin some lie at an edge
    assert margins["inset"].min() >= 0.03 - 1e-12
    # waypoints already 3 cm inside do not move; each lies on the same surface as before
    far = margins["plain"] >= 0.03
    a = np.concatenate([np.asarray(plain.guide.feet[f])[: nf[f]] for f in range(6)])
    b = np.concatenate([np.asarray(inset.guide.feet[f])[: nf[f]] for f in range(6)])
    np.testing.assert_allclose(a[far], b[far], atol=1e-12)
    assert [scm.foot_on_nearest_surface(p, plain.surfaces, r)[1] for p in a] == \
        [scm.foot_on_nearest_surface(p, plain.surfaces, r)[1] for p in b]


def _write(tmp_path, data, name="s.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def _flat():
    return yaml.safe_load(scfg._resolve("flat_ground", "scenarios").read_text())


@pytest.mark.parametrize(
    "mutate, key, words",
    [
        (lambda d: d.update(colour="red"), "colour", "unknown key"),
        (lambda d: d["goal"].update(torso=[1, 2]), "goal.torso", "3"),
        (lambda d: d["surfaces"]["floor"].update(normal=[0, 0, 0]), "surfaces.floor", "non-zero"),
        (lambda d: d["start"].update(xy=[5.0, 0.0]), "start", "rests on no contact surface"),
        (lambda d: d["search"].update(horizon=7), "search.horizon", "1–4"),
        (lambda d: d["search"].update(horizon="two"), "search.horizon", "integer"),
        (lambda d: d["search"].update(max_posture_calls=0), "search.max_posture_calls", "integer ≥ 1"),
        (lambda d: d["search"].update(deepening=-1), "search.deepening", "integer ≥ 0"),
        (lambda d: d["search"].update(balance_weight=-1.0), "search.balance_weight", "≥ 0"),
        (lambda d: d["search"].update(target="leaf"), "search.target", "one of horizon, tree"),
        (lambda d: d.update(planner="nonexistent"), "planner", "unknown planner"),
        (lambda d: d.update(robot="nonexistent"), "robot", "unknown robot"),
        (lambda d: d["guide"].update(feet={"L9": [[0, 0, 0]]}), "guide.feet.L9", "unknown leg"),
        (lambda d: d["guide"].update(patch_margin=-0.01), "guide.patch_margin", "≥ 0"),
        (lambda d: d["guide"].update(patch_margin=5.0), "guide.patch_margin", "too small for an inset"),
        (lambda d: d.update(posture={"balance_margn": 0.02}), "posture.balance_margn", "unknown key"),
        (lambda d: d.update(posture={"balance_margin": -0.02}), "posture.balance_margin", "≥ 0"),
        (lambda d: d.update(posture={"tau_min": 0.5}), "posture.tau_min", "τ_min ≤ τ_max"),
    ],
)
def test_bad_scenarios(tmp_path, mutate, key, words):
    d = _flat()
    mutate(d)
    with pytest.raises(cfg.ConfigError) as err:
        scfg.load_scenario(_write(tmp_path, d))
    assert err.value.path == key, err.value
    assert words in str(err.value)


def test_a_scenario_posture_section_overrides_its_planner_file(tmp_path):
    d = _flat()
    d["posture"] = {"balance_margin": 0.02, "blocking": {"L2": None}}
    sc = scfg.load_scenario(_write(tmp_path, d))
    base = scfg.load_scenario("flat_ground").params
    assert base.balance_margin == 0.005 and sc.params.balance_margin == 0.02
    # a table replaces the file's whole: only the legs it names keep a blocking foot
    assert base.blocking[1] == 0 and sc.params.blocking == (-1,) * 6
    others = {k: v for k, v in vars(sc.params).items() if k not in ("balance_margin", "blocking")}
    assert others == {k: v for k, v in vars(base).items() if k not in ("balance_margin", "blocking")}


def test_with_params_changes_the_problem_the_posture_generator_gets():
    sc = scfg.load_scenario("flat_ground")
    other = scm.with_params(sc, qp_backend="pallas", balance_margin=0.02)
    assert other.params.qp_backend == "pallas" and other.problem.params == pm.compiled_params(other.params)
    assert other.params.balance_margin == 0.02 and other.problem.env is sc.problem.env
    # the margin is data (Problem.balance_margin), so the two compile alike
    assert float(other.problem.balance_margin) == 0.02 and other.problem.params.balance_margin is None
    assert scm.with_params(sc, balance_margin=0.02).problem.params == sc.problem.params
    # a Problem given full parameters (the margin a constant again) is refused, not silently ignored
    import dataclasses

    stray = dataclasses.replace(sc.problem, params=sc.params)
    q0 = scm.start_configuration(sc, 0)
    with pytest.raises(ValueError, match="make_problem"):
        pm.generate_posture(stray, q0, scm.start_stance(sc, q0), 0, 0)
    assert sc.params.qp_backend == "ipm" and sc.problem.params.qp_backend == "ipm"  # the original is untouched


def test_unknown_builtin_name():
    with pytest.raises(cfg.ConfigError, match="unknown scenario 'moon_walk'.*flat_ground"):
        scfg.load_scenario("moon_walk")


def test_max_horizon_bounds_the_loader_the_planner_and_the_cli(tmp_path, capsys):
    """``scenario.MAX_HORIZON`` is the one place the horizon bound 1–4 is written."""
    from vfi_jax import cli, planner

    assert scm.MAX_HORIZON == 4
    d = _flat()
    d["search"]["horizon"] = scm.MAX_HORIZON
    sc = scfg.load_scenario(_write(tmp_path, d))
    d["search"]["horizon"] = scm.MAX_HORIZON + 1
    with pytest.raises(cfg.ConfigError, match="search.horizon: expected 1–4, got 5"):
        scfg.load_scenario(_write(tmp_path, d))
    with pytest.raises(ValueError, match="horizon: expected 1–4, got 5"):
        planner.plan(sc, horizon=scm.MAX_HORIZON + 1)
    parser = cli.build_parser()
    assert parser.parse_args(["plan", "--horizon", str(scm.MAX_HORIZON)]).horizon == scm.MAX_HORIZON
    with pytest.raises(SystemExit):
        parser.parse_args(["plan", "--horizon", str(scm.MAX_HORIZON + 1)])
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["paper_stepping_stones", "chimney_walking"])
def test_closest_on_patches_against_a_sampled_oracle(name):
    """``closest_on_patches`` (the reach test of every candidate call) gives, for random
    points, a point of each patch (on its plane, inside its edges) at least as close as the
    nearest of ~1,900 points sampled over the patch: the exact nearest point."""
    sc = scfg.load_scenario(name)
    rng = np.random.default_rng(5)
    u, v = np.meshgrid(np.linspace(0, 1, 44), np.linspace(0, 1, 44))
    for p in rng.normal(size=(25, 3)) * 0.6 + np.asarray(sc.goal) * 0.5:
        got = scm.closest_on_patches(p, sc.surfaces)
        for c, surf in zip(got, sc.surfaces):
            verts = np.asarray(surf.vertices)
            assert abs((c - verts[0]) @ surf.normal) < 1e-12
            bn, bp = boundary_planes(surf)
            assert np.all(np.einsum("kj,kj->k", bn, c - bp) <= 1e-12)
            # samples: the fan of triangles from vertex 0, each sampled on a grid
            tri = [(verts[0], verts[k], verts[k + 1]) for k in range(1, len(verts) - 1)]
            keep = (u + v) <= 1
            samples = np.concatenate([a + u[keep, None] * (b - a) + v[keep, None] * (d - a) for a, b, d in tri])
            assert np.linalg.norm(c - p) <= np.min(np.linalg.norm(samples - p, axis=-1)) + 1e-12
