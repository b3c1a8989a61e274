"""A simulated physical capture, for testing capture sessions end to end against a known matrix.

From a dataset ``T`` it plays the operator of section 4's device: for a columns step it writes,
per light, 8-bit exposure brackets of the scene under that light, seen by a prime camera that is
larger than the model's image (area-averaged back by the session), through a known camera response
curve with noise, and scaled by the light's colour and intensity (a smooth function of its
position); for a rows step it writes, per pixel, the dual camera's HDR image of the diffuser:
the pixel's row painted on the plane and warped into the dual camera through a known homography,
in the dual camera's own (unknown to the session) units. Its :meth:`calibration` measures what the
calibration step of section 4 would: light gains on a coarse grid (flat patches through brackets),
the response curve (a chart through brackets, OpenCV Debevec) and the homography (dot positions,
OpenCV findHomography).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .calibration import Calibration, homography_from_points, light_centres
from .hdr import calibrate_response, merge_brackets

#: The eight exposures of the paper ("eight images of different exposures"), one stop apart.
BRACKET_STOPS = 8


def camera_response(x: np.ndarray) -> np.ndarray:
    """The simulated camera's response before clipping: exposure ``x = E·t`` to pixel value, a 1/2.2
    gamma reaching 255 at ``x = 1`` (noise is added, then the sensor clips to [0, 255], so a
    saturated pixel reads exactly 255 as a real one does)."""
    return 255.0 * np.maximum(x, 0.0) ** (1.0 / 2.2)


@dataclass
class SimulatedCapture:
    """An operator with a device, over a known transport array.

    Parameters
    ----------
    T : ndarray of shape (H, W, C, Ly, Lx)
    camera_factor : int
        The prime camera's images are this many times the model's size in each direction.
    noise : float
        Standard deviation of the camera noise, in 8-bit pixel values, before quantisation.
    dual_scale : float
        The dual camera's units relative to the columns' (the session must align rows to columns).
    coarse : int
        Nodes per side of the calibration's light grid.
    seed : int
    dual_brackets : bool
        Write the dual camera's images as 8-bit brackets (its response then calibrated by the
        session from the first rows batch) instead of HDR EXR files.
    fixed_noise : float, optional
        A prime camera at one fixed exposure instead of brackets, for every image (columns, light
        patterns, an auto session's check) and for the calibration's gains: an HDR EXR of the
        radiance plus Gaussian noise of this share of the brightest column value, clipped at 0
        (read noise, which does not grow with the light: multiplexing pays).
    """

    T: np.ndarray
    camera_factor: int = 2
    noise: float = 0.5
    dual_scale: float = 3.7
    coarse: int = 5
    seed: int = 0
    dual_brackets: bool = False
    fixed_noise: float | None = None

    def __post_init__(self):
        H, W, C, Ly, Lx = self.T.shape
        self.rng = np.random.default_rng(self.seed)
        self.dual_size = (6 * Lx, 6 * Ly)
        DW, DH = self.dual_size
        # A mild perspective view of the plane from the dual camera: the unit square's corners land here.
        corners_uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
        corners_xy = np.array([[0.08 * DW, 0.05 * DH], [0.95 * DW, 0.10 * DH], [0.90 * DW, 0.97 * DH], [0.03 * DW, 0.90 * DH]])
        self.homography = homography_from_points(corners_uv, corners_xy)
        self.t_max = float(self.T.max())

    # -- the light's colour and intensity: smooth over the plane (bilinear, so a coarse grid holds it)
    def true_gain(self, uv: np.ndarray) -> np.ndarray:
        """``(..., C)`` gains at plane positions ``(..., 2)``."""
        u, v = uv[..., 0:1], uv[..., 1:2]
        C = self.T.shape[2]
        base = np.array([1.0, 0.9, 0.8, 0.7][:C]) if C <= 4 else np.ones(C)
        return base * (0.6 + 0.5 * u) * (1.1 - 0.4 * v)

    def _brackets(self, radiance: np.ndarray, t0: float) -> tuple[list[np.ndarray], np.ndarray]:
        times = (t0 * 2.0 ** np.arange(BRACKET_STOPS)).astype(np.float32)
        images = []
        for t in times:
            z = camera_response(radiance * t) + self.noise * self.rng.standard_normal(radiance.shape)
            images.append(np.clip(np.round(z), 0, 255).astype(np.uint8))
        return images, times

    def _fixed_exposure(self, radiance: np.ndarray) -> np.ndarray:
        """The fixed-exposure camera's HDR image of ``radiance`` (:attr:`fixed_noise`)."""
        sigma = float(self.fixed_noise) * self.t_max * float(self.true_gain(np.array([1.0, 0.0])).max())
        return np.maximum(radiance + sigma * self.rng.standard_normal(radiance.shape), 0.0).astype(np.float32)

    def _write_fixed(self, path: Path, radiance: np.ndarray) -> None:
        from ...io.images import write_exr

        write_exr(path.with_name(path.name + ".exr"), self._fixed_exposure(radiance))

    def _column_t0(self) -> float:
        # The brightest column value just below saturation in the shortest exposure.
        return 0.9 / (self.t_max * float(self.true_gain(np.array([1.0, 0.0])).max()))

    # -- calibration (section 4, "Device Setup and Calibration")
    def calibration(self) -> Calibration:
        H, W, C, Ly, Lx = self.T.shape
        chart = np.geomspace(self.t_max * 1e-3, self.t_max, 64 * 3).reshape(8, 24, 1) * np.ones((1, 1, C))
        chart_sets = [self._brackets(chart * float(self.true_gain(np.array([1.0, 0.0])).max()), self._column_t0())]
        response = calibrate_response([b for b, _ in chart_sets], [t for _, t in chart_sets])
        nodes = np.linspace(0, 1, self.coarse)
        gains = np.empty((self.coarse, self.coarse, C), np.float32)
        for i, v in enumerate(nodes):
            for j, u in enumerate(nodes):
                g = self.true_gain(np.array([u, v]))
                patch = np.ones((4, 4, C)) * g  # the diffuser lit by this light, seen from the scene side
                if self.fixed_noise is not None:  # the same fixed-exposure camera, its noise averaged over the patch
                    gains[i, j] = self._fixed_exposure(patch).reshape(-1, C).mean(0)
                    continue
                imgs, times = self._brackets(patch, 0.3 / float(g.max()))
                gains[i, j] = merge_brackets(imgs, times, response).reshape(-1, C).mean(0)
        # The dual camera's correspondence: dots at the light centres, located in the dual image.
        uv = light_centres((Ly, Lx)).reshape(-1, 2)
        p = np.c_[uv, np.ones(len(uv))] @ self.homography.T
        H_measured = homography_from_points(uv, p[:, :2] / p[:, 2:])
        return Calibration(gains=gains, homography=H_measured, dual_size=self.dual_size, response=response)

    @staticmethod
    def _write_brackets(bdir: Path, imgs, times) -> None:
        import cv2

        bdir.mkdir(exist_ok=True)
        names = {}
        for k, (im, t) in enumerate(zip(imgs, times)):
            name = f"exposure-{k}.png"
            cv2.imwrite(str(bdir / name), np.ascontiguousarray(im[..., ::-1]))
            names[name] = float(t)
        (bdir / "exposures.json").write_text(json.dumps(names))

    # -- the operator
    def capture(self, folder) -> int:
        """Capture what ``folder/batch.json`` asks for; return the number of images written."""
        folder = Path(folder)
        spec = json.loads((folder / "batch.json").read_text())
        H, W, C, Ly, Lx = self.T.shape
        f = self.camera_factor
        if spec["kind"] in ("patterns", "light-patterns", "check"):
            return self._capture_patterns(folder, spec)
        if spec["kind"] == "pixel-patterns":
            return self._capture_pixel_patterns(folder, spec)
        for it in spec["items"]:
            if spec["kind"] == "columns":
                ly, lx = divmod(int(it["light"]), Lx)
                g = self.true_gain(np.array(it["plane"], float))
                radiance = np.repeat(np.repeat(self.T[:, :, :, ly, lx] * g, f, axis=0), f, axis=1)
                if self.fixed_noise is not None:
                    self._write_fixed(folder / it["name"], radiance)
                    continue
                imgs, times = self._brackets(radiance, self._column_t0())
                self._write_brackets(folder / it["name"], imgs, times)
            else:
                y, x = divmod(int(it["pixel"]), W)
                self._write_dual(folder / it["name"], np.moveaxis(self.T[y, x], 0, -1))
        return len(spec["items"])

    def _write_dual(self, path: Path, plane: np.ndarray, brightest: float | None = None) -> None:
        """The dual camera's image of the diffuser glowing with ``plane`` ``(Ly, Lx, C)`` (in the
        transport's units, times :attr:`dual_scale`): warped by the homography, as EXR or brackets."""
        import cv2

        from ...io.images import write_exr

        Ly, Lx, C = plane.shape
        S = np.array([[1.0 / Lx, 0, 0.5 / Lx], [0, 1.0 / Ly, 0.5 / Ly], [0, 0, 1]])
        dual = cv2.warpPerspective(np.ascontiguousarray(plane * self.dual_scale, np.float32), self.homography @ S,
                                   self.dual_size, flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        dual = dual.reshape(self.dual_size[1], self.dual_size[0], C)
        if not self.dual_brackets:
            write_exr(path.with_name(path.name + ".exr"), dual)
            return
        # One exposure series for every row (as a fixed camera setting would be); a brighter image its own.
        top = self.t_max if brightest is None else brightest
        imgs, times = self._brackets(dual, 0.9 / (top * self.dual_scale))
        self._write_brackets(path, imgs, times)

    def _capture_pixel_patterns(self, folder: Path, spec: dict) -> int:
        """A pixel-patterns step (the dual setup): each pattern's PNG (one value per model pixel,
        ``/ 255``) lights the scene from the camera's side, and the dual camera images the diffuser:
        ``yᵀ T`` per channel, as a row is imaged."""
        import cv2

        H, W, C, Ly, Lx = self.T.shape
        for it in spec["items"]:
            y = cv2.imread(str(folder / it["file"]), cv2.IMREAD_GRAYSCALE).astype(np.float64) / 255.0
            plane = np.einsum("hw,hwcyx->yxc", y, self.T.astype(np.float64))
            self._write_dual(folder / it["name"], plane, brightest=max(float(plane.max()), 1e-30))
        return len(spec["items"])

    def _capture_patterns(self, folder: Path, spec: dict) -> int:
        """A pattern step: each pattern's projector PNG read back (the light values at the lights'
        dots), the scene imaged under every light at once at its value, colour and intensity, by the
        larger prime camera as 8-bit brackets (as a column is: the same response and noise), the
        shortest exposure just below saturation for that image."""
        import cv2

        from .calibration import light_centres
        from .session_patterns import pattern_values_from_image

        H, W, C, Ly, Lx = self.T.shape
        f = self.camera_factor
        g = self.true_gain(light_centres((Ly, Lx)))  # (Ly, Lx, C)
        for it in spec["items"]:
            png = cv2.imread(str(folder / it["file"]), cv2.IMREAD_GRAYSCALE)
            x = pattern_values_from_image(png, (Ly, Lx))
            radiance = np.einsum("hwcyx,yxc->hwc", self.T.astype(np.float64), x[..., None] * g)
            radiance = np.repeat(np.repeat(radiance, f, axis=0), f, axis=1)
            if self.fixed_noise is not None:
                self._write_fixed(folder / it["name"], radiance)
                continue
            imgs, times = self._brackets(radiance, 0.9 / max(float(radiance.max()), 1e-30))
            self._write_brackets(folder / it["name"], imgs, times)
        return len(spec["items"])
