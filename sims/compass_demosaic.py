"""Which DoFP demosaicing the compass should use: superpixels against bilinear interpolation
(kept on independent samples), over 20 random 612x512 12-bit frames of a CIE clear sky.

Run: python sims/compass_demosaic.py
Prints the median and largest sun-vector error and the mean squared Mahalanobis distance of the
error under the reported covariance (2 expected for an honest rank-2 covariance).
"""
import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image
from polnav.camera.presets import default_fisheye_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.compass.sun_vector import estimate_sun_vector
from polnav.geometry import direction_ned, euler_zyx_to_matrix
from polnav.sky.rayleigh import RayleighSky

rng = np.random.default_rng(3)
cam = Camera(default_fisheye_spec(612, 512, bit_depth=12))
res = {k: [] for k in ("superpixel", "interpolate")}
for case in range(20):
    sun = direction_ned(np.deg2rad(rng.uniform(15, 85)), rng.uniform(0, 2*np.pi))
    R = euler_zyx_to_matrix(*rng.uniform(-0.5, 0.5, 2), rng.uniform(0, 2*np.pi))
    fr = render_frames(cam, Scene(RayleighSky(), sun, R), NoiseSpec("sensor"), rng=case).frames
    s_true = cam.R_body_camera.T @ R.T @ sun
    for k in res:
        if k == "superpixel":
            img = stokes_image(cam, fr)
        else:
            img = stokes_image(cam, fr, "interpolate")  # the estimator keeps independent samples
        f = estimate_sun_vector(img)
        s = f.sun_camera * np.sign(f.sun_camera @ s_true)
        e = s - s_true
        m2 = e @ np.linalg.pinv(f.cov_camera) @ e
        res[k].append((np.rad2deg(np.arccos(min(1, abs(f.sun_camera @ s_true)))), m2, f.quality.n_used))
for k, v in res.items():
    v = np.array(v)
    print(k, 'median err deg', np.median(v[:,0]).round(4), 'max', v[:,0].max().round(4), 'mean M2', v[:,1].mean().round(2), 'n_used', int(np.median(v[:,2])))
