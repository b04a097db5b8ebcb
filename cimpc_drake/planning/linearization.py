"""The time-varying LCP of a Reference, expanded about the reference (paper eqs. 19-21).

The first-order model of step t is taken about the reference's whole point
(q̄_t, q̄_{t+1}, q̄_{t+2}, ū_t, γ̄_t, β̄_t): the configuration derivatives then
include ∂(B(q)ū)/∂q and ∂(J(q)ᵀλ̄)/∂q, the terms an expansion about zero
impulses drops (small for the planar robots with constant input maps, large
where B depends on the configuration, e.g. the feet's moment arms of a
point-foot model).
"""

from __future__ import annotations

from cimpc_drake.contact.tvlcp import TimeVaryingLcp

__all__ = ["EXPANSIONS", "time_varying_lcp"]

#: ``"reference"``: about (q̄, ū, γ̄, β̄); ``"zero_impulses"``: about (q̄, 0, 0, 0) (the old point)
EXPANSIONS = ("reference", "zero_impulses")


def time_varying_lcp(model, reference, *, expansion: str = "reference", **kwargs) -> TimeVaryingLcp:
    """:class:`~cimpc_drake.contact.tvlcp.TimeVaryingLcp` of ``reference`` (its q, h, stride and,
    with ``expansion="reference"``, its u, γ, β as the expansion point)."""
    if expansion not in EXPANSIONS:
        raise ValueError(f"expansion must be one of {EXPANSIONS}, got {expansion!r}")
    impulses = {}
    if expansion == "reference":
        impulses = dict(u_ref=reference.u, gamma_ref=reference.gamma, beta_ref=reference.beta)
    return TimeVaryingLcp(model, reference.q, reference.h, stride=reference.stride, **impulses, **kwargs)
