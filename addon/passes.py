"""The render passes Duality writes, named in one place.

`update_render_passes` (so the compositor and the View Layer list them) and the render
itself (so they land in the result and in multilayer EXR) both take their list from
`render_passes(settings)`. A technique (s, t) has s light vertices and t camera vertices;
its path has k = s + t - 1 edges. The names come from core.imageio.technique_name so the
EXRs written by the core and by Blender agree.
"""
from __future__ import annotations

from dataclasses import dataclass

COMBINED = "Combined"


@dataclass(frozen=True)
class TechniquePass:
    name: str           # pass name in Blender, e.g. "s1_t2" or "s1_t2_unweighted"
    s: int
    t: int
    unweighted: bool


def techniques(integrator: str, max_length: int):
    """(s, t) pairs the integrator ('PT', 'LT', 'BPT', any case) uses up to max_length edges.
    None when the core cannot be imported (then only Combined is offered)."""
    try:
        from core.render import technique_list
    except ImportError:
        return None
    return technique_list(int(max_length), str(integrator).lower())


def technique_passes(integrator: str, max_length: int, unweighted: bool):
    """The per-technique passes, weighted first, then (optionally) the unweighted ones."""
    sts = techniques(integrator, max_length)
    if not sts:
        return []
    try:
        from core.imageio import technique_name
    except ImportError:     # OpenImageIO missing: the render cannot write files, passes are still named
        def technique_name(s, t, unw=False):
            return f"s{s}_t{t}" + ("_unweighted" if unw else "")
    out = [TechniquePass(technique_name(s, t), s, t, False) for s, t in sts]
    if unweighted:
        out += [TechniquePass(technique_name(s, t, True), s, t, True) for s, t in sts]
    return out


def render_passes(props):
    """Technique passes for a `scene.duality` property group (empty when strategy passes are off)."""
    if props is None or not props.strategy_passes:
        return []
    return technique_passes(props.integrator, props.strategy_max_length, props.strategy_unweighted)
