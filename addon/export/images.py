"""The images an export reads (Image Texture and Environment Texture nodes): each once.

Reading a Blender image copies all its pixels (foreach_get) and converts them. An export
reads each image once however many nodes use it, and with an ImageStore (the rendered
viewport) not again in the next export: the store keeps what was made of each image until
a depsgraph update names the image (`forget`: painting tags it, as Cycles follows) or
Blender let go of its pixels (`forget_released`, before an export touches them: a reload,
which tags no image update; an image editor showing the image loads its pixels again at
once, and such a reload is then missed until the image is named by an update). What is
kept is the pixels alone: the warnings about an image (its colour space, missing pixels)
are said by every export, with the names of the nodes that use it then."""
from __future__ import annotations

# sources whose pixels follow the frame: read by every export
FRAME_SOURCES = {"SEQUENCE", "MOVIE"}


def image_key(image) -> tuple:
    """What a reading of `image` depends on: another data-block (of the same name, made
    anew), size, colour space or file is another image."""
    settings = getattr(image, "colorspace_settings", None)
    uid = getattr(image, "session_uid", None)
    return (image.name_full if hasattr(image, "name_full") else image.name,
            uid if uid is not None else image.as_pointer(), tuple(image.size), int(image.channels),
            bool(getattr(image, "is_float", False)), getattr(settings, "name", ""),
            str(getattr(image, "source", "")), str(getattr(image, "filepath", "")))


class ImageStore:
    """What exports made of each image, kept from one export to the next."""

    def __init__(self):
        self._kept = {}           # (use, image_key) -> value

    def get(self, key):
        return self._kept.get(key)

    def put(self, key, value) -> None:
        self._kept[key] = value

    def forget(self, name: str) -> None:
        """Drop what was made of the image `name` (it changed)."""
        self._kept = {k: v for k, v in self._kept.items() if k[1][0] != name}

    def forget_released(self, lookup) -> None:
        """Drop the images whose pixels Blender let go of (Image.has_data False: reloaded)
        or that are gone; `lookup(name)`: the image of that name or None. Called before an
        export, which loads every image it reads."""
        for name in {k[1][0] for k in self._kept}:
            image = lookup(name)
            if image is None or not getattr(image, "has_data", True):
                self.forget(name)

    def keep_only(self, keys) -> None:
        """Drop what the last export did not use (deleted or replaced images)."""
        self._kept = {k: v for k, v in self._kept.items() if k in keys}


class Images:
    """The images of one export: `get(use, image, make)` is make()'s value for that use of
    the image (('texture', srgb), ('environment', srgb)), made once per export, or once
    while `store` keeps it."""

    def __init__(self, store: ImageStore = None):
        self.store = store
        self._made = {}
        self.read = []            # the images this export read (tests: what was read again)

    def get(self, use, image, make):
        key = (use, image_key(image))
        if key in self._made:
            return self._made[key]
        keep = self.store is not None and str(getattr(image, "source", "")) not in FRAME_SOURCES
        value = self.store.get(key) if keep else None
        if value is None:
            value = make()
            self.read.append(image.name)
            if keep:
                self.store.put(key, value)
        self._made[key] = value
        return value

    def finish(self) -> None:
        """The export is done: the store keeps only what it used."""
        if self.store is not None:
            self.store.keep_only(set(self._made))
