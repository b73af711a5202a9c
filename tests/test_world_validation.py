"""The recorded world agrees with the truth (issue 20), CI-sized: one track (lake), half a lap,
four models (two that drive bidil-sim's lap, one that never steers, one that steers the wrong
way), through real bidil-drive servers. The full table is
`python -m recordings.experiments.world_validation` (docs/closed-loop.md)."""

import pytest

from recordings.experiments import world_validation as wv


def test_spearman_and_ranks():
    assert wv.spearman([(1,), (2,), (3,)], [(10,), (20,), (30,)]) == 1.0
    assert wv.spearman([(1,), (2,), (3,)], [(30,), (20,), (10,)]) == -1.0
    assert list(wv.ranks([(1.0, -0.5), (1.0, -0.3), (0.1, -5.0)])) == [2.0, 1.0, 3.0]
    assert list(wv.ranks([(5,), (5,), (1,)])) == [1.5, 1.5, 3.0]


@pytest.mark.slow
def test_the_recorded_world_agrees_with_bidil_sim_on_the_lake(tmp_path):
    panel = {n: wv.PRETRAINED / f"{n}.pt" for n in ("sim_cnn_dncp_v2", "cnn_dncp_v2")}
    panel.update(wv.control_models(tmp_path))
    out = wv.run(tmp_path, ["lake"], panel, laps=0.5, progress=False)
    res = out["results"]
    assert abs(out["widths"]["lake"] - 4.0) < 0.3  # measured from the images; bidil-sim's is 4.0 m
    for name in ("never_steer", "wrong_way"):
        assert not wv.stayed_on_road(res[name]["lake"]["sim"], 0.5) and res[name]["lake"]["recorded"]["interventions"] >= 1
    check = out["checks"]["lake"]
    assert check["passed"], (check, wv.table(res, out["widths"]))
    assert any(wv.stayed_on_road(r["lake"]["sim"], 0.5) for r in res.values())  # the check had both kinds to judge
    assert (tmp_path / "results.json").is_file()
