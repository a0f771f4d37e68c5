"""How the add-on cuts a render into the core's batches (bpy-free: the CLI reads it before
it imports bpy)."""

# Samples per core batch: progress (the image, the time limit) comes once per batch (cancel
# is asked every 0.1 s), so a batch must take well under a second: measured with BPT on one
# core, ~0.25 s (veach_mis) to ~0.66 s (lamp_room, 8 edges). Worker processes (the default)
# render as fast with it as with larger batches; threads (the fallback, or Workers: Threads)
# would gain ~1.3x from 2^17 (GIL handovers per numpy call weigh less) at ~2 s per lamp_room
# batch. Fixed, because the image of a seed depends on the batch plan: the engine and the CLI
# give the same pixels.
BATCH_SIZE = 32768

# A render of fewer batches does not start the worker processes ahead of it (each loads
# every kernel, ~1 s of a core; with a cold cache it compiles them, minutes): it renders in
# threads, and 'auto' starts the workers after its first batch if the rest outweighs that.
PRESTART_BATCHES = 8


def small_render(samples: int) -> bool:
    """Whether a render of `samples` camera samples is too small to start workers ahead."""
    return samples < PRESTART_BATCHES * BATCH_SIZE
