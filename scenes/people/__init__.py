"""Procedural people: skinned bodies, seeded identities (appearance and attributes), poses.

A person is drawn by the model of their *identity*, an int: the world names it in the
entity's template as ``human.<identity>`` (:func:`template_name`), so the renderer, ground
truth and world recordings need nothing beyond the template they already carry.
"""

from __future__ import annotations

from scenes.people.identity import Identity, identity, identity_for, rider_identity
from scenes.people.model import COCO_KEYPOINTS, COCO_SKELETON, JOINTS_3D, PersonModel, person_model

TEMPLATE_PREFIX = "human."
# Scene entities on the built-in "person" template are drawn as identities too.
PERSON_TEMPLATE = "person"


def template_name(identity_: int) -> str:
    return f"{TEMPLATE_PREFIX}{int(identity_)}"


def identity_from_template(template: str) -> int | None:
    """The identity a ``human.<n>`` template names, None for any other template."""
    if template.startswith(TEMPLATE_PREFIX):
        tail = template[len(TEMPLATE_PREFIX):]
        if tail.isdigit():
            return int(tail)
    return None


__all__ = ["COCO_KEYPOINTS", "COCO_SKELETON", "JOINTS_3D", "Identity", "PersonModel", "identity", "identity_for",
           "identity_from_template", "person_model", "rider_identity", "template_name", "TEMPLATE_PREFIX", "PERSON_TEMPLATE"]
