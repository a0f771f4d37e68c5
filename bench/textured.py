"""What node graphs cost: a .blend file and its textured twins. In the first every
material's unlinked Base Color / Color is replaced by a procedural graph of about its
brightness (Object coordinates -> Noise (detail 4) -> Color Ramp between 0.7 and 1.0 of the
colour); the second (PBR) adds the same noise on each BSDF's unlinked Roughness (Map Range
over 0.85 .. 1.15 of its value) and, through a Bump (distance 0.02), on its Normal. The
light paths stay alike and only the shader programs differ (docs/performance.md, "Node
graphs").

    .venv/bin/python bench/textured.py blend_scenes/glossy_room.blend /tmp/tex
writes /tmp/tex/glossy_room_constant.blend (the file as it was, saved by this Blender),
/tmp/tex/glossy_room_textured.blend and /tmp/tex/glossy_room_pbr.blend, and prints the
`duality render` commands to time in pairs (docs/performance.md, "Paired timings")."""
import os
import sys

import bpy

COLOUR_INPUTS = ("Base Color", "Color")
BSDFS = {"BSDF_PRINCIPLED", "BSDF_DIFFUSE", "BSDF_GLOSSY"}


def _noise(nt):
    coords, noise = nt.nodes.new("ShaderNodeTexCoord"), nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value, noise.inputs["Detail"].default_value = 4.0, 4.0
    nt.links.new(coords.outputs["Object"], noise.inputs["Vector"])
    return noise.outputs["Fac"]


def texture(material, pbr=False) -> bool:
    """Feed each unlinked colour input of the material's BSDFs a noise graph (`pbr`: their
    roughness and normal too); whether any was."""
    nt = material.node_tree
    if nt is None:
        return False
    done = False
    for node in list(nt.nodes):
        sock = next((node.inputs.get(n) for n in COLOUR_INPUTS if node.inputs.get(n) is not None), None)
        if node.type not in BSDFS or sock is None or sock.is_linked:
            continue
        rgba = tuple(sock.default_value)
        ramp = nt.nodes.new("ShaderNodeValToRGB")
        ramp.color_ramp.elements[0].color = tuple(0.7 * c for c in rgba[:3]) + (1.0,)
        ramp.color_ramp.elements[1].color = rgba[:3] + (1.0,)
        nt.links.new(_noise(nt), ramp.inputs["Fac"])
        nt.links.new(ramp.outputs["Color"], sock)
        done = True
        if pbr:
            _rough_and_bump(nt, node)
    return done


def _rough_and_bump(nt, node):
    rough = node.inputs.get("Roughness")
    if rough is not None and not rough.is_linked:
        rng = nt.nodes.new("ShaderNodeMapRange")
        r = float(rough.default_value)
        rng.inputs["To Min"].default_value, rng.inputs["To Max"].default_value = 0.85 * r, min(1.15 * r, 1.0)
        nt.links.new(_noise(nt), rng.inputs["Value"])
        nt.links.new(rng.outputs["Result"], rough)
    normal = node.inputs.get("Normal")
    if normal is not None and not normal.is_linked:
        bump = nt.nodes.new("ShaderNodeBump")
        bump.inputs["Distance"].default_value = 0.02
        nt.links.new(_noise(nt), bump.inputs["Height"])
        nt.links.new(bump.outputs["Normal"], normal)


def main(src, out_dir):
    name = os.path.splitext(os.path.basename(src))[0]
    os.makedirs(out_dir, exist_ok=True)
    bpy.ops.wm.open_mainfile(filepath=src)
    plain = os.path.join(out_dir, f"{name}_constant.blend")
    bpy.ops.wm.save_as_mainfile(filepath=plain, copy=True)
    n = sum(texture(m) for m in bpy.data.materials)
    textured = os.path.join(out_dir, f"{name}_textured.blend")
    bpy.ops.wm.save_as_mainfile(filepath=textured, copy=True)
    bpy.ops.wm.open_mainfile(filepath=src)
    for m in bpy.data.materials:
        texture(m, pbr=True)
    pbr = os.path.join(out_dir, f"{name}_pbr.blend")
    bpy.ops.wm.save_as_mainfile(filepath=pbr, copy=True)
    print(f"{n} materials textured")
    for f in (textured, pbr, plain):
        print(f"duality render {f} --output {os.path.splitext(f)[0]}.exr --integrator pt --samples 32 "
              f"--resolution 256x192 --no-technique-passes")


if __name__ == "__main__":
    main(*sys.argv[1:3])
