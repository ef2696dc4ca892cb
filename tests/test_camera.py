"""Cameras: the image/camera frame conventions, projections and rays."""

import numpy as np
import pytest

from photofit import PhotofitError
from photofit.camera import (
    OrthographicCamera,
    PerspectiveCamera,
    framing_camera,
    image_from_plane,
    look_at,
    plane_from_image,
)


def test_y_up_in_camera_is_rows_down_in_the_image():
    camera = PerspectiveCamera(100, 80, 50.0, 50.0)
    u, v, d = camera.project(np.array([[0.0, 1.0, -2.0], [1.0, 0.0, -2.0]]))
    assert v[0] < camera.cy  # above the axis -> smaller row
    assert u[1] > camera.cx  # right of the axis -> larger column
    np.testing.assert_allclose(d, [2.0, 2.0])
    np.testing.assert_allclose([u[0], v[0]], [50.0, 40.0 - 25.0])


def test_plane_image_round_trip():
    a, b = np.array([0.3, -2.0]), np.array([1.5, 0.25])
    u, v = image_from_plane(a, b, 40.0, 30.0, 12.0, 7.0)
    np.testing.assert_allclose(plane_from_image(u, v, 40.0, 30.0, 12.0, 7.0), [a, b])


@pytest.mark.parametrize(
    "camera",
    [
        PerspectiveCamera(32, 24, 30.0, 28.0, 15.5, 12.25),
        OrthographicCamera(32, 24, 10.0, 10.0),
    ],
)
def test_pixel_rays_project_back_to_pixel_centres(camera):
    origins, directions = camera.pixel_rays()
    u, v, _ = camera.project(origins + 3.0 * directions)
    uc, vc = camera.pixel_centres()
    np.testing.assert_allclose(u, uc, atol=1e-9)
    np.testing.assert_allclose(v, vc, atol=1e-9)


def test_pose_world_to_camera():
    pose = look_at([0.0, 0.0, 5.0])
    camera = OrthographicCamera(10, 10, 1.0, 1.0, pose=pose)
    np.testing.assert_allclose(camera.world_to_camera([0.0, 1.0, 0.0]), [0.0, 1.0, -5.0])
    side = look_at([5.0, 0.0, 0.0])  # looking along -x
    camera = OrthographicCamera(10, 10, 1.0, 1.0, pose=side)
    np.testing.assert_allclose(
        camera.world_to_camera([0.0, 0.0, 0.0]), [0.0, 0.0, -5.0], atol=1e-12
    )
    np.testing.assert_allclose(
        camera.directions_to_camera([1.0, 0.0, 0.0]), [0.0, 0.0, 1.0], atol=1e-12
    )


def test_view_vectors():
    persp = PerspectiveCamera(10, 10, 5.0, 5.0)
    np.testing.assert_allclose(
        persp.view_dirs([[0.0, 0.0, -3.0], [3.0, 0.0, 0.0]]), [[0, 0, 1], [-1, 0, 0]]
    )
    ortho = OrthographicCamera(10, 10, 5.0, 5.0)
    np.testing.assert_allclose(ortho.view_dirs(np.zeros((2, 3))), [[0, 0, 1], [0, 0, 1]])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"width": 0}, "width"),
        ({"height": 2.5}, "height"),
        ({"fx": 0.0}, "fx"),
        ({"cy": np.nan}, "cy"),
    ],
)
def test_bad_camera(kwargs, message):
    args = {"width": 10, "height": 10, "fx": 5.0, "fy": 5.0, **kwargs}
    with pytest.raises(PhotofitError, match=message):
        PerspectiveCamera(**args)


def test_framing_camera_fits_the_object():
    for projection in ("orthographic", "perspective"):
        camera = framing_camera(200, 100, [1.0, 2.0, 3.0], 0.5, projection)
        centre = camera.world_to_camera([1.0, 2.0, 3.0])
        u, v, _ = camera.project(centre)
        np.testing.assert_allclose([u, v], [100.0, 50.0], atol=1e-9)
