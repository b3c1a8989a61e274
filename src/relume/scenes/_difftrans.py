"""A thin Lambertian transmitter (the diffuser of the dual setup) as a Python Mitsuba BSDF.

Mitsuba 3 ships no diffuse-transmission BSDF, so the dual scene's diffuser uses this one:
``f(wi, wo) = τ / π`` when ``wi`` and ``wo`` lie on opposite sides of the surface, 0 otherwise
(no reflection). With ``τ = 1`` the irradiance ``E`` arriving on one side leaves the other side as
radiance ``E / π`` in every direction. Diffuse transmission is symmetric, so radiance and
importance transport use the same expression.
"""

from __future__ import annotations

from ._mitsuba import mitsuba

PLUGIN = "relume_difftrans"

_registered_for: str | None = None


def register() -> str:
    """Register the plugin for the current variant (once) and return its name."""
    global _registered_for
    mi = mitsuba()
    if _registered_for == mi.variant():
        return PLUGIN
    import drjit as dr

    class DiffuseTransmitter(mi.BSDF):
        def __init__(self, props):
            super().__init__(props)
            self.tau = props.get("transmittance", 1.0)
            flags = mi.BSDFFlags.DiffuseTransmission | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
            self.m_flags = flags
            self.m_components = [flags]

        def sample(self, ctx, si, sample1, sample2, active=True):
            cos_i = mi.Frame3f.cos_theta(si.wi)
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            wo = mi.Vector3f(wo.x, wo.y, dr.select(cos_i > 0, -wo.z, wo.z))  # to the other side
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = wo
            bs.pdf = dr.abs(mi.Frame3f.cos_theta(wo)) * dr.inv_pi
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseTransmission)
            bs.sampled_component = mi.UInt32(0)
            ok = active & (cos_i != 0) & (bs.pdf > 0)
            return bs, dr.select(ok, mi.Spectrum(self.tau), mi.Spectrum(0.0))

        def _lobe(self, si, wo, active):
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            return active & (cos_i * cos_o < 0), dr.abs(cos_o) * dr.inv_pi

        def eval(self, ctx, si, wo, active=True):
            ok, value = self._lobe(si, wo, active)
            return dr.select(ok, mi.Spectrum(self.tau * value), mi.Spectrum(0.0))

        def pdf(self, ctx, si, wo, active=True):
            ok, value = self._lobe(si, wo, active)
            return dr.select(ok, value, 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            ok, value = self._lobe(si, wo, active)
            return dr.select(ok, mi.Spectrum(self.tau * value), mi.Spectrum(0.0)), dr.select(ok, value, 0.0)

        def traverse(self, callback):
            pass

        def to_string(self):
            return f"DiffuseTransmitter[tau={self.tau}]"

    mi.register_bsdf(PLUGIN, lambda props: DiffuseTransmitter(props))
    _registered_for = mi.variant()
    return PLUGIN
