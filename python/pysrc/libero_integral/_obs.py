"""LIBERO's observation dictionary, with camera images drawn when first read.

robosuite renders every camera on every step; most evaluation loops read images only when the
policy decides. Here a step keeps what each camera saw (MuJoCo's abstract scene, `Frame`), and an
image is drawn the first time its key is read, from that step's scene, so an observation read
after later steps still holds its own step's images, bit for bit those drawn right away. A step
whose images nobody reads costs physics only.
"""
import json

import numpy as np

# LIBERO's image keys and our camera names.
IMAGE_KEYS = {"agentview_image": "agentview", "robot0_eye_in_hand_image": "wrist"}


def decode(key, raw, size):
    """One value of the native observation (bytes) as LIBERO gives it: a `size × size × 3`
    uint8 image, the tracks, or a float64 vector."""
    if key in IMAGE_KEYS:
        return np.frombuffer(raw, dtype=np.uint8).reshape(size, size, 3).copy()
    if key == "tracks":
        return json.loads(raw)
    return np.frombuffer(raw, dtype=np.float64).copy()


class Observation(dict):
    """A `dict` with LIBERO's keys and value types. Image values are drawn on first access by any
    route (`obs[k]`, `get`, `items`, `values`, iteration with `dict(obs)`, `copy`, pickling); the
    keys are all there from the start."""

    def __init__(self, vectors, native, frame, size):
        super().__init__()
        self._native, self._frame, self._size = native, frame, size
        self._pending = set()
        for key, camera in IMAGE_KEYS.items():
            if camera in frame.cameras:
                dict.__setitem__(self, key, None)
                self._pending.add(key)
        for key, value in vectors.items():
            dict.__setitem__(self, key, decode(key, value, size))

    def _draw(self, key):
        if key in self._pending:
            dict.__setitem__(self, key, decode(key, self._native.draw(self._frame, IMAGE_KEYS[key]), self._size))
            self._pending.discard(key)
            if not self._pending:
                self._native = self._frame = None  # nothing left to draw: let the scene go

    def _draw_all(self):
        for key in list(self._pending):
            self._draw(key)

    def __getitem__(self, key):
        self._draw(key)
        return dict.__getitem__(self, key)

    def get(self, key, default=None):
        return self[key] if key in self else default

    def pop(self, key, *default):
        if key in self:
            self._draw(key)
        return dict.pop(self, key, *default)

    def __setitem__(self, key, value):
        self._pending.discard(key)
        dict.__setitem__(self, key, value)

    def __delitem__(self, key):
        self._pending.discard(key)
        dict.__delitem__(self, key)

    # A dict subclass with its own __iter__ is merged (`dict(obs)`, `{**obs}`, `update`) through
    # keys() and __getitem__, not by copying the stored values.
    def __iter__(self):
        return dict.__iter__(self)

    def items(self):
        self._draw_all()
        return dict.items(self)

    def values(self):
        self._draw_all()
        return dict.values(self)

    def copy(self):
        self._draw_all()
        return _drawn(dict(dict.items(self)))

    def __reduce__(self):
        # Pickled and deep-copied with every image drawn: the copy needs no simulator.
        self._draw_all()
        return (_drawn, (dict(dict.items(self)),))

    def __eq__(self, other):
        self._draw_all()
        return dict.__eq__(self, other)

    __hash__ = None

    def __repr__(self):
        self._draw_all()
        return dict.__repr__(self)


def _drawn(items):
    """An `Observation` of values already drawn."""
    obs = Observation.__new__(Observation)
    dict.update(obs, items)
    obs._native = obs._frame = None
    obs._size, obs._pending = 0, set()
    return obs
