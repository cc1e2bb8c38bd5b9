"""Text bands shared by the two tools: a HUD band, a hints bar, a message line (OpenCV drawing)."""

from __future__ import annotations

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
FONT_SCALE = 0.45
LINE_PX = 18  # height of one text line in a band
PAD_PX = 6
BAND_BGR = (32, 32, 32)
TEXT_BGR = (235, 235, 235)
KEY_BGR = (90, 220, 255)  # the key names in the hints, amber
ERROR_BGR = (80, 80, 255)
NOTE_BGR = (150, 230, 150)


def text_width_px(text: str) -> int:
    return cv2.getTextSize(text, FONT, FONT_SCALE, 1)[0][0]


def put_text(image: np.ndarray, text: str, x: int, y: int, color=TEXT_BGR) -> int:
    """Draw ``text`` with its baseline at ``y``; returns the x after it."""
    cv2.putText(image, text, (x, y), FONT, FONT_SCALE, color, 1, cv2.LINE_AA)
    return x + text_width_px(text)


def band(width_px: int, lines: int) -> np.ndarray:
    return np.full((lines * LINE_PX + 2 * PAD_PX, width_px, 3), BAND_BGR, np.uint8)


def text_band(width_px: int, lines: list[tuple[str, tuple]]) -> np.ndarray:
    """A band with one (text, colour) per line."""
    out = band(width_px, max(1, len(lines)))
    for i, (text, color) in enumerate(lines):
        put_text(out, text, PAD_PX, PAD_PX + (i + 1) * LINE_PX - 5, color)
    return out


def hints_band(width_px: int, hints: list[tuple[str, str]], message: str = "", message_color=ERROR_BGR) -> np.ndarray:
    """The hints ("key", "what it does"), wrapped to the width, under an optional message line."""
    gap = text_width_px("   ")
    rows: list[list[tuple[str, str]]] = [[]]
    used = 0
    for key, what in hints:
        w = text_width_px(f"{key} {what}") + gap
        if rows[-1] and used + w > width_px - 2 * PAD_PX:
            rows.append([])
            used = 0
        rows[-1].append((key, what))
        used += w
    message_lines = _wrap(message, width_px - 2 * PAD_PX) if message else []
    out = band(width_px, len(rows) + len(message_lines))
    y = PAD_PX + LINE_PX - 5
    for line in message_lines:
        put_text(out, line, PAD_PX, y, message_color)
        y += LINE_PX
    for row in rows:
        x = PAD_PX
        for key, what in row:
            x = put_text(out, key, x, y, KEY_BGR)
            x = put_text(out, " " + what, x, y) + gap
        y += LINE_PX
    return out


def _wrap(text: str, width_px: int) -> list[str]:
    lines, current = [], ""
    for word in text.split():
        trial = f"{current} {word}".strip()
        if current and text_width_px(trial) > width_px:
            lines.append(current)
            current = word
        else:
            current = trial
    return lines + ([current] if current else [])
