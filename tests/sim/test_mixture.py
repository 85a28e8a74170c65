import json

import numpy as np
import pytest

from joulepath.errors import DatasetError
from joulepath.sim.collection.mixture import (
    GENERALIST,
    GENERALIST_SAMPLES,
    TEST_SEED_START,
    Component,
    Mixture,
    collect_mixture,
    get_mixture,
    plan_mixture,
    restore_terrains,
)
from joulepath.terrain.families import FAMILIES
from joulepath.terrain.heldout import LEFT_OUT_FAMILY


def test_generalist_is_at_the_papers_scale_with_the_documented_shares():
    plan = plan_mixture(GENERALIST, GENERALIST_SAMPLES)
    total = sum(t.n_trajectories for t in plan)
    assert abs(total - GENERALIST_SAMPLES) <= len(GENERALIST.components) and total > 107_000
    assert 420 <= len(plan) <= 420 + len(GENERALIST.components) and len({t.name for t in plan}) == len(plan)
    assert all(t.n_trajectories <= GENERALIST.per_terrain for t in plan)
    w = sum(c.weight for c in GENERALIST.components)
    for c in GENERALIST.components:
        got = sum(t.n_trajectories for t in plan if t.component == c.name) / total
        assert got == pytest.approx(c.weight / w, abs=0.002)
    assert LEFT_OUT_FAMILY not in {t.family for t in plan} and {t.family for t in plan} <= set(FAMILIES)
    assert max(t.seed for t in plan) < TEST_SEED_START
    # the list: smooth ground, planar ramps, long slopes, gravel, steps, real surveys, and MET
    assert {"met", "smooth", "ramps", "slopes", "gravel", "steps", "survey"} <= {t.family for t in plan}


def test_parameters_are_drawn_in_range_and_do_not_depend_on_the_size():
    small = {t.name: t for t in plan_mixture(GENERALIST, 2000)}
    big = {t.name: t for t in plan_mixture(GENERALIST, 20000)}
    assert set(small) <= set(big)
    for name, t in small.items():
        assert t.params == big[name].params and t.n_trajectories <= big[name].n_trajectories  # a mixture grows
    comps = {c.name: c for c in GENERALIST.components}
    for t in big.values():
        for k, (lo, hi) in comps[t.component].ranges.items():
            assert lo <= t.params[k] <= hi
    seeds = [t.params["slope_rms"] for t in big.values() if t.component == "met"]
    assert len(set(seeds)) == len(seeds)  # every MET terrain its own setting


def test_one_terrain_of_every_component_generates():
    done = set()
    for t in plan_mixture(GENERALIST, 3000):
        if t.component in done:
            continue
        done.add(t.component)
        hm = t.heightmap()
        assert np.isfinite(hm.z).all() and hm.bounds[2] == pytest.approx(t.size)
        if t.component == "flat":
            assert np.all(hm.z == 0.0)
    assert done == {c.name for c in GENERALIST.components}


def test_bad_mixtures_are_one_line_errors():
    with pytest.raises(DatasetError, match="unknown mixture 'nope'"):
        get_mixture("nope")
    with pytest.raises(DatasetError, match="weight"):
        Mixture("m", (Component("a", "met", float("nan")),))
    with pytest.raises(DatasetError, match="held out"):
        plan_mixture(Mixture("m", (Component("q", LEFT_OUT_FAMILY, 1.0),)), 10)
    with pytest.raises(DatasetError, match="reserved"):
        plan_mixture(Mixture("m", (Component("a", "met", 1.0, seed_start=TEST_SEED_START - 1),), per_terrain=1), 3)
    with pytest.raises(DatasetError, match="samples"):
        plan_mixture(GENERALIST, 0)


TINY = Mixture("tiny", (
    Component("flat", "smooth", 0.5, fixed={"tilt": (0.0, 0.0), "slope_rms": 0.0, "texture": 0.0}, size=5.0,
              resolution=0.125),
    Component("slope", "slopes", 0.5, ranges={"slope_rms": (0.0, 0.02)}, fixed={"tilt": (0.1, 0.1)}, size=5.0,
              resolution=0.125),
), per_terrain=2)


def test_collect_mixture_resumes_grows_and_restores_terrains(tmp_path):
    from joulepath.dataset import read_dataset

    out = tmp_path / "mix"
    s = collect_mixture(TINY, out, 6)
    assert s.terrains == 4 and s.terrains_run == 4 and s.n_trajectories == 6 and s.samples_run == 6
    rec = json.loads((out / "mixture.json").read_text())
    assert all(t["complete"] for t in rec["terrains"])
    flat = read_dataset(out / "flat-0000")
    slope = read_dataset(out / "slope-0000")
    # physics, not just plumbing: on the flat terrain every edge costs the rolling resistance, ~8 J (issue 12's
    # 8.2 J straight edge), and recovers nothing; on the 5.7° slope some heading recovers energy
    e_c, e_r = np.asarray(flat["energy_consumed"]), np.asarray(flat["energy_recovered"])
    assert np.all((e_c > 5.0) & (e_c < 12.0)) and np.all(e_r < 0.05 * e_c)
    assert np.ptp(np.asarray(slope["energy_consumed"])) > 2.0
    # resume: nothing left to do
    again = collect_mixture(TINY, out, 6)
    assert again.terrains_kept == 4 and again.samples_run == 0
    # a fresh checkout has the shards and manifests but no terrain copies (.gitignore'd): they regenerate exactly
    assert "*.npz" in (out / ".gitignore").read_text() and ".joulepath.lock" in (out / ".gitignore").read_text()
    copies = sorted(out.glob("*/*.npz"))
    before = {p: p.read_bytes() for p in copies}
    for p in copies:
        p.unlink()
    assert sorted(restore_terrains(out)) == copies
    assert {p: p.read_bytes() for p in copies} == before
    # growing: 6 → 10 trajectories (3 → 5 per component) keeps each full terrain, grows the 1-sample one to 2
    # (its short shard is redone whole) and adds a third terrain: 2 + 1 samples per component
    grown = collect_mixture(TINY, out, 10)
    assert grown.n_trajectories == 10 and grown.terrains == 6 and grown.terrains_kept == 2
    assert grown.samples_run == 6
    assert read_dataset(out / "flat-0000").equals(flat)
    with pytest.raises(DatasetError, match="another mixture"):
        collect_mixture(Mixture("tiny", TINY.components, per_terrain=3), out, 6)


def test_cli_mixture_bad_input_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    from joulepath import cli
    from joulepath.sim.collection import mixture

    assert cli.run(["collect", "--mixture", "nope", "--samples", "5", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "unknown mixture 'nope'" in err and err.count("\n") == 1
    assert cli.run(["collect", "--mixture", "generalist", "--terrain", "t.npz", "--out", str(tmp_path / "b")]) == 2
    assert "drop --terrain" in capsys.readouterr().err
    assert cli.run(["collect", "--mixture", "generalist", "--pairs", "--out", str(tmp_path / "p")]) == 2
    assert "--pairs and --mixture do not combine" in capsys.readouterr().err and not (tmp_path / "p").exists()
    assert cli.run(["collect", "--mixture", "generalist", "--samples", "0", "--out", str(tmp_path / "c")]) == 2
    # a small mixture end to end through the command (the registry is the only thing swapped)
    monkeypatch.setitem(mixture.MIXTURES, "tiny", TINY)
    assert cli.run(["collect", "--mixture", "tiny", "--samples", "2", "--out", str(tmp_path / "d")]) == 0
    assert "2 samples on 2 terrains" in " ".join(capsys.readouterr().out.split())
