"""Resampling model-resolution maps back to the cache grid (closed forms)."""
import numpy as np

from shelfocc.core.geometry import scale_intrinsics
from shelfocc.foundation.resample import model_to_map, resize_nearest

K = np.array([[1266.0, 0, 816.0], [0, 1266.0, 491.0], [0, 0, 1]])


def test_resize_nearest_integer_factor():
    a = np.arange(12).reshape(3, 4)
    np.testing.assert_array_equal(resize_nearest(a, (6, 8)), np.repeat(np.repeat(a, 2, 0), 2, 1))
    np.testing.assert_array_equal(resize_nearest(np.repeat(np.repeat(a, 2, 0), 2, 1), (3, 4)), a)


def test_model_to_map_undoes_resize_and_crop():
    # nuScenes 1600x900 -> MapAnything 518x294: scale 294/900, then crop (522.67 - 518) / 2 px per side
    s = 294 / 900
    crop = (1600 * s - 518) / 2
    k_model = scale_intrinsics(K, s, s)
    k_model[0, 2] -= crop
    hm, wm = 294, 518
    # model "output": the image-frame u coordinate of each model pixel centre, and its v
    uu = (np.arange(wm) + 0.5 + crop) / s
    vv = (np.arange(hm) + 0.5) / s
    out_hw = (450, 800)
    mu = model_to_map(np.broadcast_to(uu, (hm, wm)).astype(np.float32), K, k_model, (900, 1600), out_hw, fill=-1)
    mv = model_to_map(np.broadcast_to(vv[:, None], (hm, wm)).astype(np.float32), K, k_model, (900, 1600),
                      out_hw, fill=-1)
    u_out = (np.arange(800) + 0.5) * 2.0          # cache pixel centres in image coordinates
    v_out = (np.arange(450) + 0.5) * 2.0
    inside = mu[0] >= 0
    # cropped-away columns are filled, the rest sample the model pixel containing the point
    expected_out = (s * u_out - crop < 0) | (s * u_out - crop >= wm)
    np.testing.assert_array_equal(~inside, expected_out)
    assert expected_out.sum() == 8                # 3.6 cache px cropped per side
    assert np.all(np.abs(mu[0][inside] - u_out[inside]) <= 0.5 / s + 1e-3)
    assert np.all(np.abs(mv[:, 400] - v_out) <= 0.5 / s + 1e-3)


def test_model_to_map_identity_is_nearest_resize():
    a = np.random.default_rng(0).random((45, 80)).astype(np.float32)
    k_model = scale_intrinsics(K, 80 / 1600, 45 / 900)
    np.testing.assert_array_equal(model_to_map(a, K, k_model, (900, 1600), (90, 160)),
                                  resize_nearest(a, (90, 160)))
