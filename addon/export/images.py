"""The images an export reads (Image Texture and Environment Texture nodes): each once.

Reading a Blender image copies all its pixels (foreach_get) and converts them; a 4K
texture takes a good part of a second. An export reads each image once however many nodes
use it, and with an ImageStore (the rendered viewport) not again in the next export: the
store keeps what was made of each image, with the warnings making it gave (said again by
every export that uses it), until a depsgraph update names the image (`forget`)."""
from __future__ import annotations

import os


def image_key(image) -> tuple:
    """What a reading of `image` depends on: a changed size, colour space, file or file
    modification time is another image (a file changed on disk and reloaded tags no image
    update in the depsgraph)."""
    settings = getattr(image, "colorspace_settings", None)
    path = str(getattr(image, "filepath", ""))
    return (image.name_full if hasattr(image, "name_full") else image.name, tuple(image.size),
            int(image.channels), bool(getattr(image, "is_float", False)), getattr(settings, "name", ""),
            str(getattr(image, "source", "")), path, _modified(image, path))


def _modified(image, path: str) -> float:
    """The modification time of an image's file (0 for packed and generated images)."""
    if not path or getattr(image, "packed_file", None) is not None:
        return 0.0
    try:
        import bpy
        return os.stat(bpy.path.abspath(path, library=getattr(image, "library", None))).st_mtime
    except (OSError, ImportError, ValueError):
        return 0.0


class ImageStore:
    """What exports made of each image, kept from one export to the next."""

    def __init__(self):
        self._kept = {}           # (use, image_key) -> (value, warnings)

    def get(self, key):
        return self._kept.get(key)

    def put(self, key, value, said) -> None:
        self._kept[key] = (value, said)

    def forget(self, name: str) -> None:
        """Drop what was made of the image `name` (it changed)."""
        self._kept = {k: v for k, v in self._kept.items() if k[1][0] != name}

    def keep_only(self, keys) -> None:
        """Drop what the last export did not use (deleted or replaced images)."""
        self._kept = {k: v for k, v in self._kept.items() if k in keys}


class Images:
    """The images of one export: `get(use, image, make, warn)` is make(warn)'s value for
    that use of the image ('texture', 'environment'), made once per export, or once while
    `store` keeps it."""

    def __init__(self, store: ImageStore = None):
        self.store = store
        self._made = {}
        self.read = []            # the images this export read (tests: what was read again)

    def get(self, use: str, image, make, warn):
        key = (use, image_key(image))
        if key in self._made:
            return self._made[key]
        kept = self.store.get(key) if self.store is not None else None
        if kept is None:
            said = []
            value = make(said.append)
            self.read.append(image.name)
            kept = (value, said)
            if self.store is not None:
                self.store.put(key, value, said)
        value, said = kept
        for message in said:
            warn(message)
        self._made[key] = value
        return value

    def finish(self) -> None:
        """The export is done: the store keeps only what it used."""
        if self.store is not None:
            self.store.keep_only(set(self._made))
