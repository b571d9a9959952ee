"""Instructions for a synthetic episode: varied templates whose referring expressions come only from Facts."""

from __future__ import annotations

import string

import numpy as np

from alfredfc.synth.catalog import RECEPTACLE_BY_TYPE, words_of
from alfredfc.synth.layout import EpisodePlan, Fact

GOAL_TEMPLATES = (
    "Put the {t} {p} the {d}.",
    "Move the {t} to the {d}.",
    "Place the {t} {p} the {d}.",
    "Take the {t} and put it {p} the {d}.",
    "Pick up the {t} and set it down {p} the {d}.",
    "Carry the {t} over to the {d}.",
    "The {t} goes {p} the {d}.",
    "Bring the {t} to the {d}.",
)
GOTO_SOURCE = ("Walk to the {s}.", "Go to the {s} in front of you.", "Turn and head over to the {s}.",
               "Move forward to the {s}.")
PICKUP = ("Pick up the {t} from the {s}.", "Grab the {t} on the {s}.", "Take the {t}.",
          "Pick the {t} up off the {s}.")
GOTO_DEST = ("Carry it to the {d}.", "Turn around and walk to the {d}.", "Go to the {d} with the {n}.",
             "Walk over to the {d}.")
PUT = ("Put the {n} {p} the {d}.", "Place the {n} {p} the {d}.", "Set the {n} down {p} the {d}.")
PUT_OPENABLE = ("Open the {d}, put the {n} inside and close it.", "Open the {d}, place the {n} in it, then shut it.")


def annotations(rng: np.random.Generator, plan: EpisodePlan, count: int = 3) -> list[dict]:
    """``count`` turk_annotations.anns entries (one high_desc per high_pddl step before the NoOp)."""
    names = _names(plan)
    dest_kind = RECEPTACLE_BY_TYPE[plan.put.main.type_name]
    prep = "in" if dest_kind.inside else "on"
    anns = []
    for _ in range(count):
        noun = _pick(rng, words_of(plan.target.type_name))
        target = _target_phrase(rng, plan, names, noun)
        dest = _dest_phrase(rng, plan, names)
        source = _pick(rng, words_of(plan.pick.main.type_name))
        fill = {"t": target, "d": dest, "p": prep, "s": source, "n": noun}
        put_templates = PUT_OPENABLE if dest_kind.openable else PUT
        high = [_pick(rng, GOTO_SOURCE), _pick(rng, PICKUP), _pick(rng, GOTO_DEST), _pick(rng, put_templates)]
        anns.append({
            "assignment_id": _assignment_id(rng),
            "high_descs": [h.format(**fill) for h in high],
            "task_desc": _pick(rng, GOAL_TEMPLATES).format(**fill),
            "votes": [1, 1],
        })
    return anns


def _names(plan: EpisodePlan) -> dict[str, str]:
    """objectId -> canonical noun, for every thing the facts may mention."""
    things = plan.pick.furniture + plan.pick.objects + plan.put.furniture + plan.put.objects + (plan.target,)
    return {p.object_id: words_of(p.type_name)[0] for p in things}


def _facts(plan: EpisodePlan, subject: str) -> list[Fact]:
    return [f for f in plan.facts if f.subject == subject]


def _target_phrase(rng, plan: EpisodePlan, names: dict[str, str], noun: str) -> str:
    facts = _facts(plan, plan.target.object_id)
    colour = next(f.value for f in facts if f.relation == "colour")
    options = [f"{colour} {noun}", f"{colour} {noun}", f"{noun} on the {names[plan.pick.main.object_id]}"]
    for fact in facts:
        if fact.relation in ("left_of", "right_of"):
            side = "left" if fact.relation == "left_of" else "right"
            anchor = names[fact.value]
            options += [f"{noun} {side} of the {anchor}", f"{colour} {noun} to the {side} of the {anchor}"]
    return _pick(rng, options)


def _dest_phrase(rng, plan: EpisodePlan, names: dict[str, str]) -> str:
    dest = plan.put.main
    noun = _pick(rng, words_of(dest.type_name))
    options = [noun]
    for fact in _facts(plan, dest.object_id):
        if fact.relation == "colour":
            options.append(f"{fact.value} {noun}")
        elif fact.relation == "empty":
            options.append(f"empty {noun}")
        elif fact.relation == "larger_than":
            options += [f"larger {noun}", f"bigger {noun}"]
        elif fact.relation == "smaller_than":
            options += [f"smaller {noun}", f"little {noun}"]
        elif fact.relation in ("left_of", "right_of"):
            side = "left" if fact.relation == "left_of" else "right"
            options.append(f"{noun} on the {side}")
    return _pick(rng, options)


def _pick(rng: np.random.Generator, options) -> str:
    return options[int(rng.integers(len(options)))]


def _assignment_id(rng: np.random.Generator) -> str:
    alphabet = string.ascii_uppercase + string.digits
    worker = "A" + "".join(alphabet[i] for i in rng.integers(len(alphabet), size=13))
    hit = "".join(alphabet[i] for i in rng.integers(len(alphabet), size=30))
    return f"{worker}_{hit}"
