"""An estimator that cannot see a BRDF's lobe says so (issue 17): the lobe-hit criterion and its warning.

The criterion is the expected number of samples in a cone of half-angle
``lobe_width()`` about the lobe's peak; its masses are pinned here by the
closed forms of spherical caps, and the warning is checked on both sides:
the blind cases of the issue fire it, ordinary ones do not.
"""

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from radiometry.brdfs import BRDF, MODELS, Flags
from radiometry.checks import albedo
from radiometry.cli import main
from radiometry.coverage import (
    BLIND_ESTIMATORS,
    MIN_LOBE_HITS,
    UnseenLobeWarning,
    cone_mass,
    expected_lobe_hits,
    unseen_lobe_note,
    unseen_lobe_notes,
)
from radiometry.frames import spherical_direction
from radiometry.probe import probe
from radiometry.render import plans_for, render
from radiometry.scene import SceneWarning, load_scene, parse_scene

SCENES = Path(__file__).resolve().parents[2] / "experiments" / "scenes"


def _tilted(theta):
    return spherical_direction(theta, 0.3)[None]


# -- the cone masses, against closed forms of spherical caps -----------------------

@pytest.mark.parametrize("width", [1e-4, 0.05, 0.3, 1.0])
@pytest.mark.parametrize("theta", [0.0, 0.4])
def test_cone_mass_above_the_horizon_matches_the_cap_closed_forms(width, theta):
    # A cap of half-angle w about p, wholly above the horizon: uniform density 1/(2π) times its
    # area 2π(1 - cos w); cosine density z/π integrates to p_z · π sin²w / π (the part of z across p
    # averages out over the azimuth).
    if theta + width >= math.pi / 2:
        pytest.skip("cap reaches the horizon")
    p = _tilted(theta)
    np.testing.assert_allclose(cone_mass(p, width, "uniform"), [2.0 * math.sin(width / 2.0) ** 2], rtol=1e-12)
    np.testing.assert_allclose(cone_mass(p, width, "cosine"), [math.cos(theta) * math.sin(width) ** 2], rtol=1e-12)


@pytest.mark.parametrize("width", [0.1, 0.6, 1.0])
def test_cone_mass_cut_by_the_horizon_matches_the_half_cap(width):
    # Axis on the horizon: the upper half of the cap. Uniform: (1 - cos w)/2. Cosine: with z =
    # sin θ cos φ about the axis, (1/π) ∫0^w ∫-π/2^π/2 sin²θ cos φ dφ dθ = (w - sin w cos w)/π.
    p = np.array([[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(cone_mass(p, width, "uniform"), [(1.0 - math.cos(width)) / 2.0], rtol=1e-3)
    np.testing.assert_allclose(cone_mass(p, width, "cosine"),
                               [(width - math.sin(width) * math.cos(width)) / math.pi], rtol=1e-3)


def test_beckmann_lobe_hits_under_cosine_sampling():
    # Beckmann α = 1e-4 at θ = 30°: the mirror direction has z = cos 30°, the cone 1e-4 rad, so
    # N cos 30° sin²(1e-4) of 2^20 cosine samples: about 0.009, far below any usable count.
    from radiometry.brdfs import Beckmann

    wo = spherical_direction(math.radians(30.0), 0.0)[None]
    hits = expected_lobe_hits(Beckmann(alpha_x=1e-4, alpha_y=1e-4), wo, "cosine", 1 << 20)
    np.testing.assert_allclose(hits, [(1 << 20) * math.cos(math.radians(30.0)) * math.sin(1e-4) ** 2], rtol=1e-9)


def test_the_threshold_is_orders_of_magnitude_from_both_sides():
    # MIN_LOBE_HITS's documented margins: the ordinary cases at their worst direction (grazing,
    # half the cone below the horizon) are > 100x above it, α = 1e-4 even at 2^24 samples 10x below.
    grazing, normal = spherical_direction(math.pi / 2, 0.0)[None], np.array([[0.0, 0.0, 1.0]])
    ggx, lambert = MODELS["ggx"](alpha_x=0.3, alpha_y=0.3), MODELS["lambert"]()
    assert expected_lobe_hits(ggx, grazing, "uniform", 1 << 16)[0] > 100 * MIN_LOBE_HITS
    assert expected_lobe_hits(lambert, grazing, "cosine", 1 << 16)[0] > 100 * MIN_LOBE_HITS
    sharp = MODELS["beckmann"](alpha_x=1e-4, alpha_y=1e-4)
    assert expected_lobe_hits(sharp, normal, "uniform", 1 << 24)[0] < MIN_LOBE_HITS / 10
    assert expected_lobe_hits(sharp, normal, "cosine", 1 << 24)[0] < MIN_LOBE_HITS / 10


# -- the warning, both sides -------------------------------------------------------

@pytest.mark.parametrize("model, params", [("beckmann", {"alpha_x": 1e-4, "alpha_y": 1e-4}),
                                           ("ward", {"alpha_x": 1e-4, "alpha_y": 1e-4})])
def test_albedo_warns_when_the_cosine_estimator_misses_the_lobe(model, params):
    brdf = MODELS[model](**params)
    wo = spherical_direction(math.radians(30.0), 0.0)
    with pytest.warns(UnseenLobeWarning, match=r"cosine estimator.*brdf estimator") as caught:
        blind = albedo(brdf, wo, samples=1 << 16, estimator="cosine", seed=1)
    assert f"albedo ρ(wo): {model} " in str(caught[0].message)
    seen = albedo(brdf, wo, samples=1 << 16, estimator="brdf", seed=1)
    # The warning is right: the blind estimate is many of its own standard errors from the truth.
    assert seen.albedo - blind.albedo > 0.3
    assert blind.stderr < 1e-10


@pytest.mark.parametrize("model, params, estimator", [
    ("lambert", {}, "cosine"),
    ("lambert", {}, "uniform"),
    ("ggx", {"alpha_x": 0.3, "alpha_y": 0.3}, "uniform"),
    ("ggx", {"alpha_x": 0.3, "alpha_y": 0.3}, "cosine"),
])
@pytest.mark.parametrize("theta", [0.0, 30.0, 75.0, 89.0, 90.0])
def test_albedo_stays_quiet_in_ordinary_cases(model, params, estimator, theta):
    brdf = MODELS[model](**params)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnseenLobeWarning)
        albedo(brdf, spherical_direction(math.radians(theta), 0.0), samples=1 << 16, estimator=estimator, seed=0)


def test_the_brdf_estimator_is_never_checked():
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnseenLobeWarning)
        for name, cls in MODELS.items():
            for params in cls.examples():
                albedo(cls(**params), [0.0, 0.0, 1.0], samples=64, estimator="brdf", seed=0)


# -- lobe_width: an explicit answer per model ----------------------------------------

def _old_sharpness(p):
    """main's _brdf_sharpness, kept here to show that auto's inputs are unchanged."""
    if "alpha_x" in p:
        return float(np.sqrt(p["alpha_x"] * p["alpha_y"]))
    for key in ("n", "nu"):
        if key in p:
            n = p[key] if key == "n" else np.sqrt(p["nu"] * p["nv"])
            return float(np.sqrt(2.0 / (n + 2.0)))
    return 1.0


@pytest.mark.parametrize("name", sorted(set(MODELS) - {"mirror"}))
def test_lobe_width_is_what_auto_planned_with(name):
    for params in MODELS[name].examples():
        brdf = MODELS[name](**params)
        assert brdf.lobe_width() == _old_sharpness(brdf.params()), params


def test_mirror_lobe_width_is_zero():
    assert MODELS["mirror"]().lobe_width() == 0.0


@dataclass(frozen=True, eq=False)
class _GlossyWithoutWidth(BRDF):
    name = "test-glossy-no-width"

    @property
    def flags(self):
        return Flags.GLOSSY

    def eval(self, wo, wi):
        return np.zeros(np.broadcast_shapes(wo.shape, wi.shape)[:-1])


def test_a_glossy_model_without_a_width_is_an_error_not_a_silent_default():
    with pytest.raises(NotImplementedError, match="test-glossy-no-width.*lobe_width"):
        _GlossyWithoutWidth().lobe_width()
    with pytest.raises(NotImplementedError, match="lobe_width"):
        albedo(_GlossyWithoutWidth(), [0.0, 0.0, 1.0], samples=16, estimator="uniform")


# -- scenes: probe, render, and the shipped scenes' own estimators -------------------

def _sharp_dome(estimator, alpha=1e-3):
    doc = {"camera": {"position": [0, 0, 4], "look_at": [0, 0, 0], "width": 4, "height": 4, "fov": 20},
           "materials": {"shiny": {"brdf": "ggx", "alpha_x": alpha, "alpha_y": alpha}},
           "objects": [{"name": "ball", "mesh": "sphere", "subdivisions": 1, "material": "shiny"}],
           "lights": [{"type": "sky", "sky": 1.0, "ground": 0.2}],
           "render": {"spp": 16, "estimator": estimator}}
    return parse_scene(doc, base_dir=Path("."))


def _lobe_notes(notes):
    return [n for n in notes if "in the lobe" in n]


def test_probe_notes_a_blind_estimator_only():
    # Probe's notes convention: a SceneWarning on stderr and the result's "notes".
    scene = _sharp_dome("auto")
    with pytest.warns(SceneWarning, match="probe radiance of material 'shiny'.*uniform estimator"):
        blind = probe(scene, [0, 0, 0], [0, 0, 1], wo=[0, 0, 1], samples=4096, estimator="uniform")
    assert len(_lobe_notes(blind["notes"])) == 1
    seen = probe(scene, [0, 0, 0], [0, 0, 1], wo=[0, 0, 1], samples=4096, estimator="auto")
    assert _lobe_notes(seen["notes"]) == []


def test_render_notes_a_blind_estimator_only():
    with pytest.warns(SceneWarning, match="render at 16 spp.*'shiny'.*cosine estimator"):
        blind = render(_sharp_dome("cosine"), progress=False)
    assert len(_lobe_notes(blind.notes)) == 1
    assert _lobe_notes(render(_sharp_dome("auto"), progress=False).notes) == []


@pytest.mark.parametrize("path", sorted(SCENES.glob("*.toml")), ids=lambda p: p.stem)
def test_the_shipped_scenes_own_estimators_stay_quiet(path):
    # render's own check, run on each shipped scene's plans without rendering it.
    scene = load_scene(path)
    plans = plans_for(scene, scene.render.estimator)
    assert unseen_lobe_notes(scene.materials, plans, 1.0, scene.render.spp, what="render") == []


# -- the CLI: a note on stderr and in --json ---------------------------------------

def test_cli_albedo_note_on_stderr_and_in_json(capsys):
    code = main(["albedo", "beckmann", "--param", "alpha_x=1e-4", "--param", "alpha_y=1e-4",
                 "--theta", "30", "--estimator", "cosine", "--samples", "4096", "--json"])
    out, err = capsys.readouterr()
    assert code == 0
    notes = json.loads(out)["notes"]
    assert len(notes) == 1 and "beckmann" in notes[0] and "brdf estimator" in notes[0]
    assert f"radiometry albedo: note: {notes[0]}" in err


def test_cli_albedo_default_command_has_no_note(capsys):
    code = main(["albedo", "lambert", "--theta", "30", "--samples", "4096", "--estimator", "cosine", "--json"])
    out, err = capsys.readouterr()
    assert code == 0 and json.loads(out)["notes"] == [] and "note:" not in err
    assert main(["albedo", "ggx", "--theta", "30", "--samples", "4096", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["notes"] == [] and "note:" not in err


def test_hemispherical_albedo_lobe_hits_and_warning():
    # wo drawn with density 2c dc: E[c] sin²w = (2/3) sin²w of the cosine samples land in a narrow
    # lobe's cone (its cut by the horizon, for c < w, is negligible at w = 1e-4).
    from radiometry.brdfs import Beckmann
    from radiometry.checks import hemispherical_albedo
    from radiometry.coverage import mean_lobe_hits

    sharp = Beckmann(alpha_x=1e-4, alpha_y=1e-4)
    np.testing.assert_allclose(mean_lobe_hits(sharp, "cosine", 1 << 20), (1 << 20) * 2.0 / 3.0 * math.sin(1e-4) ** 2,
                               rtol=1e-3)
    with pytest.warns(UnseenLobeWarning, match="hemispherical albedo.*over wo drawn cosine-weighted"):
        hemispherical_albedo(sharp, samples=4096, estimator="cosine")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnseenLobeWarning)
        hemispherical_albedo(MODELS["ggx"](alpha_x=0.3, alpha_y=0.3), samples=1 << 14, estimator="uniform")


def test_cli_probe_note_in_json(capsys, tmp_path):
    path = tmp_path / "sharp.toml"
    path.write_text('[materials.shiny]\nbrdf = "ggx"\nalpha_x = 1e-3\nalpha_y = 1e-3\n\n'
                    '[[lights]]\ntype = "sky"\nsky = 1.0\nground = 0.2\n')
    argv = ["probe", str(path), "--at", "0,0,0", "--normal", "0,0,1", "--samples", "4096", "--json"]
    assert main(argv + ["--estimator", "uniform"]) == 0
    out, err = capsys.readouterr()
    notes = _lobe_notes(json.loads(out)["notes"])
    assert len(notes) == 1 and "'shiny'" in notes[0] and "brdf estimator" in notes[0]
    assert f"radiometry probe: note: {notes[0]}" in err
    assert main(argv + ["--estimator", "brdf"]) == 0
    assert _lobe_notes(json.loads(capsys.readouterr().out)["notes"]) == []


@pytest.mark.parametrize("estimator", BLIND_ESTIMATORS)
@pytest.mark.parametrize("samples", [1, 4, 16])
def test_a_diffuse_model_has_no_lobe_to_miss(estimator, samples):
    # Lambert's weights f cos / p are bounded (2 kd under uniform sampling): even 4 samples are an honest,
    # noisy estimate, not a blind one (the bench's 4-spp uniform renders of a Lambert dome noted it before).
    wo = np.array([[0.0, 0.0, 1.0]])
    assert unseen_lobe_note(MODELS["lambert"](kd=0.8), wo, estimator, samples, what="albedo") is None
    assert unseen_lobe_note(MODELS["ward"](kd=0.8, ks=0.1, alpha_x=1e-4, alpha_y=1e-4), wo, estimator, samples,
                            what="albedo") is not None
