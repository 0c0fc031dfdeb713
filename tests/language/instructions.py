"""Instruction table shared by the parser tests and benchmarks/language.py.

Each row: (instruction, expected target phrase, expected landmarks in order).
Styles: VLN-Game ``instruction_text`` (the paper's example), GOAT-Bench language
goals, imperatives, relative clauses, multi-sentence, ObjectNav single words.
"""

from __future__ import annotations

INSTRUCTION_TABLE: list[tuple[str, str, list[str]]] = [
    # the paper's examples
    ("king size bed located near the chest drawer, painting, curtain, and pillow",
     "king size bed", ["chest drawer", "painting", "curtain", "pillow"]),
    ("go to the round dark wooden table near the staircase", "round dark wooden table", ["staircase"]),
    ("find a sink", "sink", []),
    # VLN-Game style
    ("toilet located near the sink, bathtub, and towel", "toilet", ["sink", "bathtub", "towel"]),
    ("tv stand located near the couch, lamp, and plant", "tv stand", ["couch", "lamp", "plant"]),
    ("A toilet located next to a bathtub and a sink", "toilet", ["bathtub", "sink"]),
    ("the kitchen counter near the stove and oven", "kitchen counter", ["stove", "oven"]),
    # GOAT-Bench style descriptions
    ("a black leather couch next to coffee table", "black leather couch", ["coffee table"]),
    ("round dark wooden table near the staircase", "round dark wooden table", ["staircase"]),
    ("a white toilet with a towel rack above it", "white toilet", ["towel rack"]),
    ("the queen-sized bed with white sheets and a headboard",
     "queen-sized bed", ["white sheets", "headboard"]),
    ("double bed with a blue blanket near the wardrobe", "double bed", ["blue blanket", "wardrobe"]),
    ("a bookshelf filled with books next to the desk", "bookshelf", ["books", "desk"]),
    ("a lamp on the nightstand beside the bed", "lamp", ["nightstand", "bed"]),
    ("the small round table in front of the couch", "small round table", ["couch"]),
    ("microwave on top of the counter", "microwave", ["counter"]),
    ("a 3-seat sofa near the window", "3-seat sofa", ["window"]),
    ("toilet paper next to the toilet", "toilet paper", ["toilet"]),
    ("sofa with cushions facing the television", "sofa", ["cushions", "television"]),
    ("a refrigerator with magnets, close to the kitchen sink", "refrigerator", ["magnets", "kitchen sink"]),
    ("the mirror above the sink in the bathroom", "mirror", ["sink", "bathroom"]),
    ("the stool under the kitchen counter, near the fridge", "stool", ["kitchen counter", "fridge"]),
    # subjects and copulas
    ("The white sink is located in the bathroom, below the mirror and next to the towel",
     "white sink", ["bathroom", "mirror", "towel"]),
    ("The bed is between the nightstand and the wardrobe", "bed", ["nightstand", "wardrobe"]),
    ("There is a wooden chair in front of the desk", "wooden chair", ["desk"]),
    ("The plant is on the floor next to the window", "plant", ["floor", "window"]),
    ("The couch faces the television.", "couch", ["television"]),
    ("Your goal is the bookshelf in the living room", "bookshelf", ["living room"]),
    ("The target is a green plant next to the sofa", "green plant", ["sofa"]),
    # imperatives
    ("Go to the bed near the window", "bed", ["window"]),
    ("find the brown leather sofa next to the lamp", "brown leather sofa", ["lamp"]),
    ("Find the chest of drawers to the left of the bed", "chest of drawers", ["bed"]),
    ("Go to the kitchen and find the fridge", "fridge", ["kitchen"]),
    ("Walk past the sofa and stop at the TV on the left side of the room", "tv", ["sofa", "room"]),
    ("Please navigate to the black office chair under the desk", "black office chair", ["desk"]),
    ("Look for a potted plant on the windowsill", "potted plant", ["windowsill"]),
    ("Can you find the blue armchair beside the fireplace?", "blue armchair", ["fireplace"]),
    ("Stop at the refrigerator in the kitchen", "refrigerator", ["kitchen"]),
    ("Head over to the dining table surrounded by six chairs", "dining table", ["six chairs"]),
    ("Find the gray armchair in the corner of the living room", "gray armchair", ["living room"]),
    ("Navigate to the fireplace between the two bookshelves", "fireplace", ["two bookshelves"]),
    ("Go up to the kitchen island near the fridge and the stove", "kitchen island", ["fridge", "stove"]),
    ("Walk towards the desk with a computer monitor on it", "desk", ["computer monitor"]),
    ("take me to the washing machine in the laundry room", "washing machine", ["laundry room"]),
    ("Go to the bedroom and look for the nightstand next to the bed", "nightstand", ["bedroom", "bed"]),
    ("Go straight and find the painting on the left wall", "painting", ["wall"]),
    ("Locate the small nightstand to the right of the bed with a lamp on it",
     "small nightstand", ["bed", "lamp"]),
    ("find the picture of a dog above the couch", "picture of dog", ["couch"]),
    ("Approach the vase of flowers on the dining table", "vase of flowers", ["dining table"]),
    ("Could you please head to the coffee table in the living room?", "coffee table", ["living room"]),
    ("Navigate towards the large mirror hanging over the sink", "large mirror", ["sink"]),
    ("Make your way to the bench at the end of the hallway", "bench", ["hallway"]),
    ("I am looking for the blue towel beside the bathtub.", "blue towel", ["bathtub"]),
    ("I want you to find the lamp which is between the two armchairs", "lamp", ["two armchairs"]),
    ("I need to find the refrigerator", "refrigerator", []),
    ("Go find the clock on the wall above the TV", "clock", ["wall", "tv"]),
    ("Head to the bathroom. The towel is hanging on the rack next to the shower.",
     "towel", ["bathroom", "rack", "shower"]),
    ("the second drawer of the dresser", "second drawer", ["dresser"]),
    # ObjectNav-style queries
    ("chair", "chair", []),
    ("tv", "tv", []),
    ("TV", "tv", []),
    ("bathtub", "bathtub", []),
    ("potted plant", "potted plant", []),
]  # fmt: skip

UNPARSABLE: list[str] = [
    "",
    "   ",
    "???",
    "... !!! ,,,",
    "12345",
    "go left",
    "turn around and go straight",
    "hello",
    "it",
    "Gehe zum Bett neben dem Fenster",
    "Va au lit près de la fenêtre",
    "Ve a la cama junto a la ventana",
    "去卧室找床",
    "ベッドの近くの窓に行って",
]
