"""The declared schemas (optsample.config.Field) and the experiments that use them.

Oracles: the documented rules of optsample.config (types, ranges, choices, list shapes, renamed
keys; each error one ConfigError line naming the key, the value and what was expected), and
properties of the bundled schemas (every key documented, the study files set only what differs,
old key names refused with the new one suggested, a study named after its file).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from optsample import config
from optsample.config import Field, Renamed, defaults_of, describe, validate_config
from optsample.errors import ConfigError
from optsample.experiments import greedy_vs_horizon, problem1, problem2
from optsample.study import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"
EXPERIMENTS = {"problem1": problem1, "problem2": problem2, "greedy_vs_horizon": greedy_vs_horizon}

TOY = {
    "Ts": Field(1.0, gt=0.0, unit="s", doc="sampling time"),
    "steps": Field(10, ge=1, doc="samples"),
    "solver": Field("ipopt", choices=("ipopt", "sqpmethod"), doc="solver"),
    "shape": Field("square", choices=("square", "triangle", "line"), doc="shape"),
    "accel": Field(None, type=float, nullable=True, gt=0.0, doc="limit or null"),
    "share": Field(0.5, ge=0.0, le=1.0, doc="a share"),
    "starts": Field([[1.0, 2.0]], min_length=1, doc="starts",
                    items=Field([0.0, 0.0], length=2, items=Field(0.0), expect="[x, y] in m")),
    "horizons": Field([5], unique=True, items=Field(1, ge=1), doc="horizons"),
    "free": Field({}, doc="free-form"),
    "sec": {"a": Field(1.0, doc="a"), "old": Renamed("sec.a")},
}


@pytest.mark.parametrize(("key", "value", "message"), [
    ("Ts", 0.0, "Ts must be > 0 s, got 0.0"),
    ("Ts", float("nan"), "Ts must be a finite number > 0 s, got nan"),
    ("Ts", "x", "Ts must be a number, got 'x' (a string)"),
    ("steps", 0, "steps must be an integer >= 1, got 0"),
    ("solver", "snopt", "solver must be 'ipopt' or 'sqpmethod', got 'snopt'"),
    ("shape", "squre", "shape must be one of 'square', 'triangle', 'line', got 'squre'; did you "
                       "mean 'square'?"),
    ("accel", 0.0, "accel must be > 0, got 0.0"),
    ("share", 1.5, "share must be >= 0 and <= 1, got 1.5"),
    ("starts", [], "starts must list at least 1 entry, got []"),
    ("starts", [[1.0]], "starts[0] must be [x, y] in m, got [1.0]"),
    ("starts", [[1.0, "a"]], "starts[0] must be [x, y] in m, got [1.0, 'a']"),
    ("horizons", [5, 0], "horizons[1] must be an integer >= 1, got 0"),
    ("horizons", [5, 5], "horizons must not repeat an entry, got [5, 5]"),
])
def test_field_messages(key, value, message):
    """Oracle: the module's documented rules; the message names the key, the value and what was
    expected, in one line."""
    cfg = defaults_of(TOY)
    cfg[key] = value
    with pytest.raises(ConfigError) as info:
        validate_config(TOY, cfg)
    assert str(info.value) == message


def test_valid_defaults_nullable_and_free_form_pass():
    """Oracle: the rules: the defaults are valid; null where nullable, any mapping where free."""
    cfg = defaults_of(TOY)
    assert "old" not in cfg["sec"]  # renamed keys have no default
    validate_config(TOY, cfg)
    cfg.update(accel=0.5, free={"anything": [1, 2]})
    validate_config(TOY, cfg)


def test_renamed_key_suggests_the_new_one():
    """Oracle: the rule for Renamed: unknown, with the new dotted key suggested."""
    with pytest.raises(ConfigError, match=r"^unknown key 'sec.old' \(renamed\); did you mean "
                                          r"'sec.a'\?$"):
        config.resolve(TOY, {"sec": {"old": 2.0}})


def test_cross_field_checks_run_after_the_fields():
    """Oracle: validate_config's contract: the checks see a configuration whose fields are valid."""
    seen = []
    validate_config(TOY, defaults_of(TOY), [lambda cfg: seen.append(cfg["steps"])])
    assert seen == [10]


def _fields(schema, prefix=""):
    for key, node in schema.items():
        if isinstance(node, Renamed):
            continue
        if isinstance(node, dict) and node:
            yield from _fields(node, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", node


@pytest.mark.parametrize("kind", sorted(EXPERIMENTS))
def test_every_key_is_declared_with_a_doc_and_valid_defaults(kind):
    """Property: every key of every experiment's schema is a Field with a one-line doc; the
    defaults pass the schema's own checks (and the experiment's cross-field ones); describe()
    lists every field."""
    mod = EXPERIMENTS[kind]
    fields = list(_fields(mod.SCHEMA))
    for dotted, node in fields:
        assert isinstance(node, Field), dotted
        assert node.doc.strip() and "\n" not in node.doc, dotted
    if kind != "problem2":  # problem2's default room is empty: its checks need a model only
        validate_config(mod.SCHEMA, defaults_of(mod.SCHEMA), mod.CHECKS)
    assert len(describe(mod.SCHEMA)) >= len(fields)


def test_problem1_defaults_are_the_table72_study():
    """Property: the schema's defaults are the single source of the Table 7.2 study: its file
    sets nothing else but the hand-over rule (the reproduction keeps the late, relative-std rule;
    the schema's default is the plume-independent "localised" rule, docs/robust.md), so the
    resolved study equals the defaults but for that one key."""
    user = config.load_yaml(STUDIES / "problem1_table72.yaml")
    assert set(user) <= {"kind", "description", "fit"}
    assert user["fit"] == {"trust": {"rule": "relative-std"}}
    cfg = load_study("problem1_table72").config
    want = defaults_of(problem1.SCHEMA)
    want["fit"]["trust"]["rule"] = "relative-std"
    assert {k: v for k, v in cfg.items() if k not in config.COMMON_KEYS} == want


def test_greedy_vs_horizon_shares_problem1_sections():
    """Property: the shared sections are Problem 1's own fields (one declaration), and the study
    file sets only values that differ from the defaults."""
    for key in greedy_vs_horizon.SHARED:
        assert greedy_vs_horizon.SCHEMA[key] is problem1.SCHEMA[key]
    user = config.load_yaml(STUDIES / "greedy_vs_horizon.yaml")
    d = defaults_of(greedy_vs_horizon.SCHEMA)

    def leaves(tree, prefix=""):
        for k, v in tree.items():
            if isinstance(v, dict) and v and k != "room":
                yield from leaves(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v

    for dotted, value in leaves(user):
        if dotted == "kind":
            continue
        assert config.get(d, dotted) != value, f"{dotted} repeats its default"


@pytest.mark.parametrize("name", ["problem1_table72", "greedy_vs_horizon"])
def test_every_value_set_in_a_study_file_has_a_reason(name):
    """Property: every leaf value set in the study file carries a comment (its reason)."""
    for ln in (STUDIES / f"{name}.yaml").read_text().splitlines():
        if not ln.strip() or ln.lstrip().startswith("#"):
            continue
        _, _, value = ln.partition(":")
        if value.strip() and not value.strip().startswith("#"):
            assert "#" in value, f"no reason given for {ln.strip()!r}"


@pytest.mark.parametrize(("study", "override", "new"), [
    ("problem1_table72", "fit.global.n_xy=5", "fit.global_start"),
    ("greedy_vs_horizon", "fit.global.refine=1", "fit.global_start"),
    ("problem1_table72", "greedy.ridge=1e-6", "greedy.regularisation"),
    ("greedy_vs_horizon", "greedy.ridge=1e-6", "greedy.regularisation"),
    ("problem1_table72", "mission.dt=1.0", "mission.Ts"),
    ("problem2_room1", "mission.dt=1.0", "mission.Ts"),
    ("problem2_room1", "fit.t0_range=[0, 1]", "fit.global_start.t0_min"),
])
def test_old_key_names_suggest_the_new_ones(study, override, new):
    """Oracle: the rename table declared in the schemas: an old name is an unknown key, and the
    one-line message suggests its new name."""
    with pytest.raises(ConfigError) as info:
        load_study(study, [override])
    msg = str(info.value)
    assert msg.startswith("unknown key ") and f"did you mean {new!r}?" in msg and "\n" not in msg


def test_new_names_are_used():
    """Oracle: the rename (one name each): Problem 1's and Problem 2's global start is the same
    section, greedy and horizon share 'regularisation', the sampling time is Ts everywhere."""
    p1, p2, gvh = (defaults_of(m.SCHEMA) for m in (problem1, problem2, greedy_vs_horizon))
    assert set(p1["fit"]["global_start"]) == set(p2["fit"]["global_start"])
    assert "regularisation" in gvh["greedy"] and "regularisation" in gvh["horizon"]
    assert all("Ts" in d["mission"] and "dt" not in d["mission"] for d in (p1, p2, gvh))


def test_custom_study_is_named_after_its_file(tmp_path):
    """Oracle: the naming rule: a study without ``name:`` is named after its file (so its
    results go to results/<file name>, not over a bundled study's); ``name:`` wins."""
    path = tmp_path / "my_plume.yaml"
    path.write_text("kind: problem1\nmonte_carlo: {seeds: 2}\n", encoding="utf-8")
    assert load_study(str(path)).name == "my_plume"
    path.write_text("kind: greedy_vs_horizon\n", encoding="utf-8")
    assert load_study(str(path)).name == "my_plume"
    path.write_text("kind: problem1\nname: other\n", encoding="utf-8")
    assert load_study(str(path)).name == "other"
    assert load_study("problem1_table72").name == "problem1_table72"
