"""Catalog classes, registered on import. One module per family of objects."""

from scenes.objects import food, toys, household, tools  # noqa: F401, I001  (ids: scenes.class_ids)
