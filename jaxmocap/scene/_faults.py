"""Faults injected into rendered scenes: hidden hands, an empty view, blank frames, light steps.

A fault acts on the frames ``start <= k < stop`` of a scene (``stop`` exclusive; ``None``: to
the last frame) and is part of the :class:`jaxmocap.scene.SceneConfig` (``faults``), so a faulty
recording is as deterministic as a clean one (same seed, same images bit for bit) and, outside
the fault's frames, identical to the clean recording of the same seed.

Kinds (:data:`FAULT_KINDS`):

``hide_hand``
    An occluder covers the hand's silhouette (dilated by ``margin`` pixels, painted in
    ``colour``, a neutral grey) in both images: the hand is there but no skin is visible. It is
    drawn before the lighting, blur and noise, like any surface of the scene. ``hand`` is
    ``"left"``, ``"right"`` or ``"both"`` (the subject's hands).
``leave_view``
    The person is out of view: the frames show the empty room (lighting, blur and noise as
    usual).
``black``
    All-black frames (every pixel 0), as from a covered lens or a dropped exposure.
``saturated``
    All-white frames (every pixel 255), as from a flash or a blown exposure.
``lighting_step``
    A sudden change of illumination: every pixel ``v`` becomes ``gain * v + offset`` (8-bit
    levels, clipped) from frame ``start``, on top of the scene's slow lighting change.

The ground truth's ``hand_visible`` is False for a hidden hand, and for both hands during
``leave_view``, ``black`` and ``saturated`` frames.
"""

from __future__ import annotations

from typing import NamedTuple


FAULT_KINDS = ("hide_hand", "leave_view", "black", "saturated", "lighting_step")
"""The kinds of :class:`Fault`."""

_HANDS = {"left": (0,), "right": (1,), "both": (0, 1)}


class Fault(NamedTuple):
    """One fault over the frames ``start <= k < stop`` of a scene (see the module docstring)."""

    kind: str
    """One of :data:`FAULT_KINDS`."""
    start: int
    """First frame of the fault."""
    stop: int | None = None
    """One past the last frame of the fault (None: to the end of the recording)."""
    hand: str = "right"
    """``hide_hand``: the subject's ``"left"``, ``"right"`` or ``"both"`` hands."""
    gain: float = 0.55
    """``lighting_step``: factor on every pixel value."""
    offset: float = 0.0
    """``lighting_step``: added to every pixel value (8-bit levels)."""
    colour: tuple[int, int, int] = (118, 118, 118)
    """``hide_hand``: RGB of the occluder."""
    margin: int = 4
    """``hide_hand``: dilation of the covered silhouette (pixels)."""

    def end(self, num_frames: int) -> int:
        """One past the fault's last frame in a scene of ``num_frames`` frames."""
        return num_frames if self.stop is None else min(int(self.stop), num_frames)

    def active(self, k: int) -> bool:
        """Whether frame ``k`` is inside the fault."""
        return self.start <= k and (self.stop is None or k < self.stop)

    def arms(self) -> tuple[int, ...]:
        """The arms (0 left, 1 right) whose hand the fault takes out of view."""
        if self.kind == "hide_hand":
            return _HANDS[self.hand]
        if self.kind == "lighting_step":
            return ()
        return (0, 1)


def check_faults(faults, num_frames: int) -> tuple[Fault, ...]:
    """Validate a scene's faults against its number of frames; returns them as a tuple.

    Raises:
        ValueError: naming the fault and the field that is wrong.
    """
    if isinstance(faults, Fault):
        raise ValueError("SceneConfig.faults must be a sequence of Fault, got a single Fault")
    try:
        items = tuple(faults)
    except TypeError:
        raise ValueError(f"SceneConfig.faults must be a sequence of Fault, got {faults!r}") from None
    out = []
    for i, f in enumerate(items):
        where = f"fault {i}"
        if not isinstance(f, Fault):
            raise ValueError(f"{where}: must be a jaxmocap.scene.Fault, got {type(f).__name__}")
        if f.kind not in FAULT_KINDS:
            raise ValueError(f"{where}: unknown kind {f.kind!r}; kinds: {', '.join(FAULT_KINDS)}")
        if isinstance(f.start, bool) or not isinstance(f.start, int) or not 0 <= f.start < num_frames:
            raise ValueError(f"{where} ({f.kind}): start must be a frame in [0, {num_frames}), got {f.start!r}")
        if f.stop is not None and (
            isinstance(f.stop, bool) or not isinstance(f.stop, int) or not f.start < f.stop <= num_frames
        ):
            raise ValueError(
                f"{where} ({f.kind}): stop must be None or an int in ({f.start}, {num_frames}], got {f.stop!r}"
            )
        if f.hand not in _HANDS:
            raise ValueError(f"{where} ({f.kind}): hand must be 'left', 'right' or 'both', got {f.hand!r}")
        if not (isinstance(f.gain, (int, float)) and 0.0 <= f.gain <= 10.0):
            raise ValueError(f"{where} ({f.kind}): gain must be a number in [0, 10], got {f.gain!r}")
        if not (isinstance(f.offset, (int, float)) and -255.0 <= f.offset <= 255.0):
            raise ValueError(f"{where} ({f.kind}): offset must be in [-255, 255], got {f.offset!r}")
        if len(f.colour) != 3 or not all(isinstance(c, int) and 0 <= c <= 255 for c in f.colour):
            raise ValueError(f"{where} ({f.kind}): colour must be three ints 0-255, got {f.colour!r}")
        if isinstance(f.margin, bool) or not isinstance(f.margin, int) or not 0 <= f.margin <= 50:
            raise ValueError(f"{where} ({f.kind}): margin must be an int in [0, 50], got {f.margin!r}")
        out.append(f)
    return tuple(out)


def fault_metadata(f: Fault) -> dict:
    """A JSON-able description of a fault (for scene.json)."""
    d = {"kind": f.kind, "start": int(f.start), "stop": None if f.stop is None else int(f.stop)}
    if f.kind == "hide_hand":
        d.update(hand=f.hand, colour_rgb=[int(c) for c in f.colour], margin_px=int(f.margin))
    elif f.kind == "lighting_step":
        d.update(gain=float(f.gain), offset=float(f.offset))
    return d


def parse_fault(text: str) -> Fault:
    """A :class:`Fault` from ``KIND:START[:STOP][,key=value...]`` (the ``--fault`` option).

    ``STOP`` is exclusive and may be empty (to the end). Keys: ``hand`` (left, right, both),
    ``gain``, ``offset``, ``margin``, ``colour`` (R/G/B). Example:
    ``hide_hand:15:25,hand=left`` or ``lighting_step:30:,gain=0.5``.
    """
    head, *opts = text.split(",")
    parts = head.split(":")
    if len(parts) not in (2, 3) or not parts[0]:
        raise ValueError(f"fault {text!r}: expected KIND:START[:STOP][,key=value...]")
    kind = parts[0]
    try:
        start = int(parts[1])
        stop = int(parts[2]) if len(parts) == 3 and parts[2] != "" else None
    except ValueError:
        raise ValueError(f"fault {text!r}: START and STOP must be integers") from None
    kw: dict = {}
    for opt in opts:
        key, sep, val = opt.partition("=")
        try:
            if not sep:
                raise ValueError
            if key == "hand":
                kw[key] = val
            elif key in ("gain", "offset"):
                kw[key] = float(val)
            elif key == "margin":
                kw[key] = int(val)
            elif key == "colour":
                rgb = tuple(int(c) for c in val.split("/"))
                if len(rgb) != 3:
                    raise ValueError
                kw[key] = rgb
            else:
                raise KeyError(key)
        except KeyError:
            raise ValueError(
                f"fault {text!r}: unknown key {key!r} (hand, gain, offset, margin, colour)"
            ) from None
        except ValueError:
            raise ValueError(f"fault {text!r}: bad value in {opt!r}") from None
    return Fault(kind, start, stop, **kw)
