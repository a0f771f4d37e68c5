"""Drawing the rendered viewport's frame with Blender's gpu module (Blender 3.4 to 5.x).

The frame (progressive.Frame: RGBA float32, scene linear, bottom row first) becomes a
half-float texture, drawn over the whole region between bind_display_space_shader and
its unbind, as Cycles draws: in Blender 3.4 to 5.x that binds the plain image shader, the
texture is drawn in scene linear and Blender applies the scene's colour management (view
transform, look, exposure) when it shows the viewport; the texture preset's own image
shader is that same shader. A texture is made only when a new frame arrived; a redraw in between draws the
one it has (a few milliseconds)."""
from __future__ import annotations


class Display:
    def __init__(self):
        self.texture = None
        self.frame = None

    def _texture(self, frame):
        import gpu
        if frame is not self.frame or self.texture is None:
            h, w, _ = frame.rgba.shape
            data = gpu.types.Buffer("FLOAT", w * h * 4, frame.rgba.ravel())
            self.texture = gpu.types.GPUTexture((w, h), format="RGBA16F", data=data)
            self.frame = frame
        return self.texture

    def draw(self, engine, context, scene, frame) -> None:
        """Draw `frame` (None: nothing yet) over the region of context, or over its part
        the view's render region covers."""
        if frame is None:
            return
        import gpu
        from gpu_extras.presets import draw_texture_2d
        texture = self._texture(frame)
        region = context.region
        x0, y0, x1, y1 = frame.window            # the render region, when the view has one
        gpu.state.blend_set("ALPHA_PREMULT")
        engine.bind_display_space_shader(scene)
        try:
            draw_texture_2d(texture, (x0 * region.width, y0 * region.height),
                            (x1 - x0) * region.width, (y1 - y0) * region.height)
        finally:                                  # Blender's own drawing goes on after this
            engine.unbind_display_space_shader()
            gpu.state.blend_set("NONE")
