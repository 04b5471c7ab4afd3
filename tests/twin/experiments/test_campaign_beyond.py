"""Campaign files for the beyond-the-paper work: ``[[grid]]`` (a union of grids, duplicates
removed) and ``paired`` (runs differing only in the listed fields share their world seed)."""

from __future__ import annotations

from pathlib import Path

import pytest

import twin.experiments.plan as C

ROOT = Path(__file__).resolve().parents[3]

UNION = """
name = "union"
replicates = 3
seed = 7
[base]
robots = 2
duration = 5
scenario = "combined"
[[grid]]
pfddr = [false]
[[grid]]
pfddr = [true]
detector = ["median", "reactive", "trend"]
[[grid]]
pfddr = [true]
detector = ["median", "trend"]
diagnostics = ["periodic"]
[[grid]]
pfddr = [true]
detector = ["median"]
"""


def _key(c):
    return (c.pfddr, c.detector, c.diagnostics)


def test_array_of_grids_is_the_union_of_their_combinations_without_duplicates():
    camp = C.load(UNION)
    # 1 + 3 + 2 configurations; the last table's only point repeats the second table's first
    configs = sorted({_key(c) for c in camp.runs})
    assert configs == sorted(
        [
            (False, "median", "off"),
            (True, "median", "off"),
            (True, "reactive", "off"),
            (True, "trend", "off"),
            (True, "median", "periodic"),
            (True, "trend", "periodic"),
        ]
    )
    assert len(camp.runs) == 6 * 3
    assert len({c.digest() for c in camp.runs}) == len(camp.runs)
    assert all(c.robots == 2 and c.scenario == "combined" and c.duration == 5.0 for c in camp.runs)
    # order: table by table, each configuration's replicates together
    assert [_key(c) for c in camp.runs[:4]] == [(False, "median", "off")] * 3 + [
        (True, "median", "off")
    ]


def test_a_single_grid_table_expands_as_before():
    single = C.load("replicates = 2\n[grid]\nscenario = ['ideal', 'motor']\nfaulty = [1]\n")
    as_array = C.load("replicates = 2\n[[grid]]\nscenario = ['ideal', 'motor']\nfaulty = [1]\n")
    assert [c.to_dict() for c in single.runs] == [c.to_dict() for c in as_array.runs]
    # seeds are derived as always: from the config (seed aside), campaign seed and replicate
    c = single.runs[1]
    assert c.seed == C.derive_seed(0, c, 1)


def test_without_paired_every_configuration_has_its_own_seeds():
    camp = C.load(UNION)
    assert len({c.seed for c in camp.runs}) == len(camp.runs)
    for c in camp.runs:
        assert c.seed in {C.derive_seed(7, c, r) for r in range(3)}


def test_paired_fields_share_the_world_seed_per_replicate():
    camp = C.load('paired = ["detector", "diagnostics", "pfddr"]\n' + UNION)
    by_config: dict[tuple, list[int]] = {}
    for c in camp.runs:
        by_config.setdefault(_key(c), []).append(c.seed)
    seeds = list(by_config.values())
    assert len(seeds) == 6 and all(s == seeds[0] for s in seeds)  # same seed, replicate by rep
    assert len(set(seeds[0])) == 3  # replicates still differ
    # digests still differ: each run is stored on its own
    assert len({c.digest() for c in camp.runs}) == len(camp.runs)
    # a field not paired still changes the seed
    two = C.load(
        'paired = ["pfddr"]\nreplicates = 1\n[[grid]]\nscenario = ["combined", "ideal"]'
        "\npfddr = [false, true]\n"
    )
    by = {(c.scenario, c.pfddr): c.seed for c in two.runs}
    assert by["combined", False] == by["combined", True]
    assert by["ideal", False] == by["ideal", True] != by["combined", True]


def test_paired_only_partly_pairs():
    camp = C.load('paired = ["detector"]\n' + UNION)
    seeds = {}
    for c in camp.runs:
        seeds.setdefault(_key(c), []).append(c.seed)
    assert seeds[True, "median", "off"] == seeds[True, "trend", "off"]
    assert seeds[True, "median", "off"] != seeds[False, "median", "off"]  # pfddr not paired
    assert seeds[True, "median", "periodic"] != seeds[True, "median", "off"]


@pytest.mark.parametrize(
    "text, where",
    [
        ("grid = []", "grid"),
        ("grid = 3", "grid"),
        ("[[grid]]\npfddr = [true]\n[[grid]]\nwarp = [1]", r"grid\[2\]\.warp"),
        ("[[grid]]\nrobots = []", r"grid\[1\]\.robots"),
        ("[[grid]]\npfddr = [true]\n[[grid]]\ndetector = ['oracle']", r"grid\[2\] point.*detector"),
        ("[[grid]]\nseed = [1]", r"grid\[1\]\.seed"),
        ("paired = 'detector'", "paired"),
        ("paired = ['warp']", "paired: 'warp'"),
        ("paired = ['seed']", "paired: 'seed'"),
        ("paired = [1]", "paired"),
    ],
)
def test_bad_grids_and_pairs_name_the_key(text, where):
    with pytest.raises(C.CampaignError, match=where):
        C.load(text)


def test_the_detectors_campaign_file():
    camp = C.load((ROOT / "campaigns" / "detectors.toml").read_text())
    keys = {(c.scenario, c.pfddr, c.detector, c.diagnostics) for c in camp.runs}
    want = {(s, False, "median", "off") for s in ("combined", "ideal")}
    for det, diag in (
        ("median", "off"),
        ("reactive", "off"),
        ("trend", "off"),
        ("median", "periodic"),
        ("trend", "periodic"),
    ):
        want |= {(s, True, det, diag) for s in ("combined", "ideal")}
    assert keys == want
    assert len(camp.runs) == len(want) * 10
    assert all(c.duration == 900.0 and c.robots == 5 for c in camp.runs)
    # paired: within a scenario every configuration sees the same degradation seeds
    for scenario in ("combined", "ideal"):
        per = {}
        for c in camp.runs:
            if c.scenario == scenario:
                per.setdefault((c.pfddr, c.detector, c.diagnostics), []).append(c.seed)
        assert len({tuple(v) for v in per.values()}) == 1


def test_the_scaling_campaign_file_pairs_pfddr_off_and_on():
    camp = C.load((ROOT / "campaigns" / "scaling.toml").read_text())
    assert {c.robots for c in camp.runs} == {5, 10, 20, 50}
    seeds: dict[int, dict[bool, list[int]]] = {}
    for c in camp.runs:
        if c.scenario == "combined":
            seeds.setdefault(c.robots, {}).setdefault(c.pfddr, []).append(c.seed)
    assert all(by[False] == by[True] for by in seeds.values())
    assert len({c.digest() for c in camp.runs}) == len(camp.runs)
    # the study's three arms, at least three seeds each below 50 robots (issue 15)
    arms: dict[tuple, int] = {}
    for c in camp.runs:
        key = (c.robots, c.scenario, c.pfddr)
        arms[key] = arms.get(key, 0) + 1
    for n in (5, 10, 20):
        for arm in (("ideal", False), ("combined", False), ("combined", True)):
            assert arms[(n, *arm)] >= 3


PER_TABLE = """
replicates = 1
[base]
robots = 2
duration = 5
scenario = "combined"
[[grid]]
robots = [50]
[[grid]]
robots = [5, 10]
scenario = ["combined", "ideal"]
replicates = 3
[[grid]]
robots = [10]
scenario = ["ideal"]
replicates = 4
"""


def test_a_grid_table_may_set_its_own_replicates_and_raising_them_keeps_the_stored_seeds():
    camp = C.load(PER_TABLE)
    count = {}
    for c in camp.runs:
        count[(c.robots, c.scenario)] = count.get((c.robots, c.scenario), 0) + 1
    # the top level's 1 for the first table, 3 for the second; a point in two tables: the larger
    assert count == {(50, "combined"): 1, (5, "combined"): 3, (5, "ideal"): 3,
                     (10, "combined"): 3, (10, "ideal"): 4}  # fmt: skip
    # replicate r of a point has one seed whatever the count: a first replicate run before the
    # count was raised is still the campaign's
    before = C.load(PER_TABLE.replace("replicates = 3\n", ""))
    seeds_now = {(c.robots, c.scenario, c.seed) for c in camp.runs}
    assert {(c.robots, c.scenario, c.seed) for c in before.runs} <= seeds_now


@pytest.mark.parametrize(
    "text, message",
    [
        ("[[grid]]\nrobots = [5]\nreplicates = 0\n", "grid[1].replicates: must be an integer"),
        ("[[grid]]\nrobots = [5]\nreplicates = [2]\n", "grid[1].replicates: must be an integer"),
        ("[grid]\nrobots = [5]\nreplicates = 2\n", "grid.replicates: a [grid] table uses"),
    ],
)
def test_a_bad_table_replicates_is_named(text, message):
    with pytest.raises(C.CampaignError, match=message.replace("[", r"\[").replace("]", r"\]")):
        C.load(text)
