"""What a node graph on the colour costs: a .blend file and its textured twin, every
material's unlinked Base Color / Color replaced by a procedural graph of about its
brightness (Object coordinates -> Noise (detail 4) -> Color Ramp between 0.7 and 1.0 of the
colour), so that the light paths stay alike and only the shader programs differ
(docs/performance.md, "Node graphs").

    .venv/bin/python bench/textured.py blend_scenes/glossy_room.blend /tmp/tex
writes /tmp/tex/glossy_room_constant.blend (the file as it was, saved by this Blender) and
/tmp/tex/glossy_room_textured.blend, and prints the two `duality render` commands to pair
with farm-bench."""
import os
import sys

import bpy

COLOUR_INPUTS = ("Base Color", "Color")
BSDFS = {"BSDF_PRINCIPLED", "BSDF_DIFFUSE", "BSDF_GLOSSY"}


def texture(material) -> bool:
    """Feed each unlinked colour input of the material's BSDFs a noise graph; whether any was."""
    nt = material.node_tree
    if nt is None:
        return False
    done = False
    for node in list(nt.nodes):
        sock = next((node.inputs.get(n) for n in COLOUR_INPUTS if node.inputs.get(n) is not None), None)
        if node.type not in BSDFS or sock is None or sock.is_linked:
            continue
        rgba = tuple(sock.default_value)
        coords, noise, ramp = (nt.nodes.new(t) for t in ("ShaderNodeTexCoord", "ShaderNodeTexNoise",
                                                         "ShaderNodeValToRGB"))
        noise.inputs["Scale"].default_value, noise.inputs["Detail"].default_value = 4.0, 4.0
        ramp.color_ramp.elements[0].color = tuple(0.7 * c for c in rgba[:3]) + (1.0,)
        ramp.color_ramp.elements[1].color = rgba[:3] + (1.0,)
        nt.links.new(coords.outputs["Object"], noise.inputs["Vector"])
        nt.links.new(noise.outputs["Fac"], ramp.inputs["Fac"])
        nt.links.new(ramp.outputs["Color"], sock)
        done = True
    return done


def main(src, out_dir):
    name = os.path.splitext(os.path.basename(src))[0]
    os.makedirs(out_dir, exist_ok=True)
    bpy.ops.wm.open_mainfile(filepath=src)
    plain = os.path.join(out_dir, f"{name}_constant.blend")
    bpy.ops.wm.save_as_mainfile(filepath=plain, copy=True)
    n = sum(texture(m) for m in bpy.data.materials)
    textured = os.path.join(out_dir, f"{name}_textured.blend")
    bpy.ops.wm.save_as_mainfile(filepath=textured, copy=True)
    print(f"{n} materials textured")
    for f in (textured, plain):
        print(f"duality render {f} --output {os.path.splitext(f)[0]}.exr --integrator pt --samples 32 "
              f"--resolution 256x192 --no-technique-passes")


if __name__ == "__main__":
    main(*sys.argv[1:3])
