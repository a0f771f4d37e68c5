"""How the add-on cuts a render into the core's batches (bpy-free: the CLI reads it before
it imports bpy)."""

# Samples per core batch: progress (the image, the time limit) comes once per batch (cancel
# is asked every 0.1 s), so a batch must take well under a second: measured with BPT on one
# core, ~0.25 s (veach_mis) to ~0.66 s (lamp_room, 8 edges). Worker processes render as
# fast with it as with larger batches; threads would gain a little from 2^17 (GIL handovers
# per numpy call weigh less) at ~2 s per lamp_room batch. Fixed, because the image of a seed depends on the batch plan: the engine and the CLI
# give the same pixels.
BATCH_SIZE = 32768

# A render of fewer batches renders in threads from its start: numba's kernels and Embree
# release the GIL, so two threads render the Cornell box as fast as two worker processes
# (PT within ~15%, BPT faster), and each worker costs ~1.6 s of a core to start (Python,
# the renderer's imports, its kernels). Measured on two cores (whole `duality render`
# processes, 5 pairs): a 32-spp render of the Cornell box at 256 x 256 (64 batches) took
# 0.77x as long in threads as with workers started ahead. Larger renders start the workers
# ahead, and 'auto' still hands a render to them after its first batch if the rest
# outweighs their start (core.render's _Runner).
PRESTART_BATCHES = 256


def small_render(samples: int) -> bool:
    """Whether a render of `samples` camera samples is too small to start workers ahead."""
    return samples < PRESTART_BATCHES * BATCH_SIZE
