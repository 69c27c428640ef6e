"""The semantic id of every catalog class: the numbers written into datasets
(``instances_semantic`` maps, ``dataset.json``'s ``class_ids``).

Fixed here, never derived from the order in which the object modules register their
classes: a new class gets the next free number, a removed one leaves a gap. 0 is the
background. ``tests/scenes/test_catalog_ids.py`` holds the golden copy."""

CLASS_IDS: dict[str, int] = {
    "banana": 1,
    "apple": 2,
    "orange": 3,
    "lemon": 4,
    "pear": 5,
    "carrot": 6,
    "juice box": 7,
    "soda can": 8,
    "ketchup bottle": 9,
    "rubik's cube": 10,
    "toy car": 11,
    "tennis ball": 12,
    "rubber duck": 13,
    "teddy bear": 14,
    "lego brick": 15,
    "dice": 16,
    "toy block": 17,
    "mug": 18,
    "cup": 19,
    "bowl": 20,
    "spoon": 21,
    "marker": 22,
    "pen": 23,
    "glue stick": 24,
    "eraser": 25,
    "book": 26,
    "sponge": 27,
    "spray bottle": 28,
    "toothbrush": 29,
    "remote control": 30,
    "water bottle": 31,
    "stapler": 32,
    "screwdriver": 33,
    "hammer": 34,
    "wrench": 35,
    "pliers": 36,
    "scissors": 37,
    "tape roll": 38,
    "padlock": 39,
    "battery": 40,
}
