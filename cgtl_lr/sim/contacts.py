"""Who touches whom in the cell: contact queries over MuJoCo's active contacts (ground truth).

`ContactQuery` is the one scan: the active contacts between a body of one set and a body of
another, found in one vectorised look-up of `data.contact` in a geom-pair table built once
per query. `GripContacts` asks it what the gripper holds; the throw asks it when the thrown
object leaves the fingers and when it first touches anything else.
"""

from __future__ import annotations

import mujoco
import numpy as np

from cgtl_lr.sim.cell import Cell


def body_mask(model: mujoco.MjModel, body_ids) -> np.ndarray:
    """A (nbody,) bool mask that is True at `body_ids`: a body set for `ContactQuery`."""
    mask = np.zeros(model.nbody, dtype=bool)
    mask[np.asarray(body_ids, dtype=int)] = True
    return mask


class ContactQuery:
    """The contacts between a body in `side_a` and a body in `side_b` (body masks)."""

    def __init__(self, model: mujoco.MjModel, side_a: np.ndarray, side_b: np.ndarray):
        forward = np.outer(side_a, side_b)  # body pairs (a, b)
        geom_body = model.geom_bodyid
        self._geom_body = geom_body
        self._hit = (forward | forward.T)[np.ix_(geom_body, geom_body)]  # geom pairs, either way
        self._forward = forward[np.ix_(geom_body, geom_body)]

    def indices(self, data: mujoco.MjData) -> np.ndarray:
        """Indices into `data.contact` of the matching contacts, in MuJoCo's order."""
        geoms = data.contact.geom
        return self._hit[geoms[:, 0], geoms[:, 1]].nonzero()[0]

    def any(self, data: mujoco.MjData) -> bool:
        return self.indices(data).size > 0

    def pairs(self, data: mujoco.MjData) -> np.ndarray:
        """(k, 2) body ids of the matching contacts, each oriented (side_a, side_b)."""
        geoms = data.contact.geom[self.indices(data)]
        bodies = self._geom_body[geoms]
        forward = self._forward[geoms[:, 0], geoms[:, 1]]
        return np.where(forward[:, None], bodies, bodies[:, ::-1])


class GripContacts:
    """What the gripper of one compiled cell touches, by object index (-1: none)."""

    def __init__(self, cell: Cell):
        model = cell.model
        self.model = model
        self.gripper = body_mask(model, cell.gripper_body_ids)
        objects = body_mask(model, cell.object_body_ids)
        self.left, self.right = (int(b) for b in cell.finger_body_ids)
        self._pads = ContactQuery(model, body_mask(model, cell.finger_body_ids), objects)
        self._gripper = ContactQuery(model, self.gripper, objects)
        self.object_of_body = np.full(model.nbody, -1, dtype=int)
        self.object_of_body[cell.object_body_ids] = np.arange(len(cell.object_body_ids))
        self.object_body_ids = cell.object_body_ids

    def held_object(self, data: mujoco.MjData) -> int:
        """The object touching both finger pads' bodies (the lowest index if several)."""
        pairs = self._pads.pairs(data)
        both = np.intersect1d(pairs[pairs[:, 0] == self.left, 1], pairs[pairs[:, 0] == self.right, 1])
        return int(self.object_of_body[both].min()) if both.size else -1

    def lifted_object(self, data: mujoco.MjData, heights: np.ndarray) -> int:
        """Of the objects touching any gripper body, the highest (`heights`: per object)."""
        pairs = self._gripper.pairs(data)
        if not len(pairs):
            return -1
        touching = np.unique(self.object_of_body[pairs[:, 1]])
        return int(touching[np.argmax(heights[touching])])

    def object_mask(self, obj: int) -> np.ndarray:
        return body_mask(self.model, [self.object_body_ids[obj]])

    def gripper_query(self, obj: int) -> ContactQuery:
        """Contacts between object `obj` and the gripper (pads, fingers, palm)."""
        return ContactQuery(self.model, self.object_mask(obj), self.gripper)

    def apart_from_gripper_query(self, obj: int) -> ContactQuery:
        """Contacts between object `obj` and anything but the gripper."""
        return ContactQuery(self.model, self.object_mask(obj), ~self.gripper)
