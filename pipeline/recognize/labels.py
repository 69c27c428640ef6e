"""The recognizer's output vocabularies: the catalog's classes and the colour names the
reasoner measures and parses (``pipeline.reasoning.colour.COLOUR_NAMES``).

Classes are in sorted order, not the catalog's registration order, and a trained model
stores the list it was trained with; :func:`check_vocabulary` refuses weights whose
lists differ from today's."""

from __future__ import annotations

from functools import cache

from pipeline.reasoning.colour import COLOUR_NAMES

COLOURS: tuple[str, ...] = COLOUR_NAMES


@cache
def class_list() -> tuple[str, ...]:
    from scenes.catalog import class_names

    return tuple(sorted(class_names()))
