"""An environment map's alpha channel carries nothing the lab uses: it must be 1, not silently dropped."""

import numpy as np
import pytest

from radiometry.lights import EnvMapLight


def test_an_opaque_alpha_channel_is_dropped(tmp_path):
    rgba = np.ones((4, 8, 4))
    rgba[..., :3] = 0.25
    np.save(tmp_path / "map.npy", rgba)
    light = EnvMapLight.from_file(tmp_path / "map.npy")
    np.testing.assert_array_equal(light.image, np.full((4, 8, 3), 0.25))


def test_a_transparent_alpha_channel_is_refused(tmp_path):
    rgba = np.ones((4, 8, 4))
    rgba[1, 2, 3] = 0.5
    np.save(tmp_path / "map.npy", rgba)
    with pytest.raises(ValueError, match=r"map.npy: the alpha channel must be 1 everywhere or absent .* "
                                         r"got values in \[0.5, 1\]"):
        EnvMapLight.from_file(tmp_path / "map.npy")
