"""What a synthetic room may contain: real ALFRED type names, how each is drawn, and the words for it.

Type names and room kinds follow ALFRED's pick_and_place_simple episodes (kitchens are scenes 1-30, living rooms
201-230, bedrooms 301-330, bathrooms 401-430; note the real spelling ``Glassbottle``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ObjectKind:
    type_name: str
    shape: str  # one of render.OBJECT_SHAPES
    size: tuple[int, int]  # typical (width, height) in pixels at the pickup distance
    rooms: str  # room kinds it occurs in: k=kitchen, l=living room, b=bedroom, t=bathroom
    words: tuple[str, ...]  # natural names, the first is the canonical one


@dataclass(frozen=True)
class ReceptacleKind:
    type_name: str
    style: str  # one of render.FURNITURE_STYLES
    size: tuple[int, int]  # typical (width, height) in pixels
    rooms: str
    words: tuple[str, ...]
    openable: bool = False  # needs OpenObject before the put (and CloseObject after)
    inside: bool = False  # things are put "in" it rather than "on" it
    id_type: str = ""  # first objectId segment when it differs (Sink|...|SinkBasin)


OBJECTS: tuple[ObjectKind, ...] = (
    ObjectKind("AlarmClock", "box", (34, 30), "b", ("alarm clock", "clock")),
    ObjectKind("Apple", "round", (26, 26), "k", ("apple",)),
    ObjectKind("BaseballBat", "long", (78, 12), "b", ("baseball bat", "bat")),
    ObjectKind("BasketBall", "round", (40, 40), "b", ("basketball", "ball")),
    ObjectKind("Book", "flat", (44, 14), "lb", ("book",)),
    ObjectKind("Bowl", "dish", (40, 20), "kl", ("bowl",)),
    ObjectKind("Box", "box", (50, 40), "lb", ("box", "cardboard box")),
    ObjectKind("Bread", "loaf", (44, 24), "k", ("bread", "loaf of bread")),
    ObjectKind("ButterKnife", "long", (40, 6), "k", ("butter knife",)),
    ObjectKind("CD", "disc", (30, 8), "b", ("cd", "compact disc")),
    ObjectKind("Candle", "tall", (14, 32), "t", ("candle",)),
    ObjectKind("CellPhone", "flat", (26, 8), "b", ("cell phone", "phone", "mobile phone")),
    ObjectKind("Cloth", "flat", (40, 10), "bt", ("cloth", "rag")),
    ObjectKind("CreditCard", "flat", (24, 6), "lb", ("credit card", "card")),
    ObjectKind("Cup", "tall", (20, 26), "k", ("cup",)),
    ObjectKind("DishSponge", "box", (24, 12), "kt", ("sponge", "dish sponge")),
    ObjectKind("Egg", "round", (16, 22), "k", ("egg",)),
    ObjectKind("Fork", "long", (36, 6), "k", ("fork",)),
    ObjectKind("Glassbottle", "bottle", (16, 44), "k", ("glass bottle", "bottle")),
    ObjectKind("HandTowel", "flat", (36, 12), "t", ("hand towel", "towel")),
    ObjectKind("Kettle", "tall", (36, 36), "k", ("kettle", "tea kettle")),
    ObjectKind("KeyChain", "disc", (18, 8), "lb", ("key chain", "keys", "set of keys")),
    ObjectKind("Knife", "long", (48, 8), "k", ("knife",)),
    ObjectKind("Ladle", "long", (46, 10), "k", ("ladle",)),
    ObjectKind("Laptop", "flat", (60, 30), "lb", ("laptop", "laptop computer")),
    ObjectKind("Lettuce", "round", (36, 32), "k", ("lettuce", "head of lettuce")),
    ObjectKind("Mug", "tall", (24, 26), "b", ("mug", "coffee mug")),
    ObjectKind("Newspaper", "flat", (46, 10), "l", ("newspaper", "paper")),
    ObjectKind("Pan", "dish", (56, 14), "k", ("pan", "frying pan")),
    ObjectKind("Pen", "long", (30, 5), "b", ("pen",)),
    ObjectKind("Pencil", "long", (30, 5), "b", ("pencil",)),
    ObjectKind("PepperShaker", "tall", (12, 26), "k", ("pepper shaker", "pepper")),
    ObjectKind("Pillow", "box", (56, 34), "lb", ("pillow", "cushion")),
    ObjectKind("Plate", "dish", (50, 10), "l", ("plate",)),
    ObjectKind("Plunger", "long", (18, 56), "t", ("plunger",)),
    ObjectKind("Pot", "dish", (46, 30), "k", ("pot", "cooking pot")),
    ObjectKind("Potato", "round", (28, 22), "k", ("potato",)),
    ObjectKind("RemoteControl", "flat", (34, 8), "lb", ("remote control", "remote", "tv remote")),
    ObjectKind("SaltShaker", "tall", (12, 26), "k", ("salt shaker", "salt")),
    ObjectKind("SoapBar", "box", (20, 10), "t", ("soap bar", "bar of soap")),
    ObjectKind("SoapBottle", "bottle", (18, 36), "kt", ("soap bottle", "bottle of soap", "soap dispenser")),
    ObjectKind("Spoon", "long", (34, 7), "k", ("spoon",)),
    ObjectKind("SprayBottle", "bottle", (18, 40), "t", ("spray bottle",)),
    ObjectKind("Statue", "tall", (20, 42), "lb", ("statue", "figurine")),
    ObjectKind("TennisRacket", "long", (70, 22), "b", ("tennis racket", "racket")),
    ObjectKind("TissueBox", "box", (36, 22), "lbt", ("tissue box", "box of tissues")),
    ObjectKind("ToiletPaper", "tall", (22, 22), "t", ("toilet paper", "roll of toilet paper")),
    ObjectKind("Tomato", "round", (26, 24), "k", ("tomato",)),
    ObjectKind("Vase", "bottle", (22, 40), "l", ("vase",)),
    ObjectKind("Watch", "disc", (18, 8), "lb", ("watch", "wrist watch")),
    ObjectKind("WateringCan", "tall", (40, 34), "l", ("watering can",)),
    ObjectKind("WineBottle", "bottle", (16, 48), "k", ("wine bottle", "bottle of wine")),
)

SLICEABLE = ("Apple", "Bread", "Lettuce", "Potato", "Tomato")  # may be picked as '<Type>Sliced'

RECEPTACLES: tuple[ReceptacleKind, ...] = (
    ReceptacleKind("ArmChair", "seat", (120, 110), "lb", ("arm chair", "chair", "armchair")),
    ReceptacleKind("BathtubBasin", "basin", (230, 90), "t", ("bathtub", "tub"), inside=True, id_type="Bathtub"),
    ReceptacleKind("Bed", "seat", (240, 100), "b", ("bed",)),
    ReceptacleKind("Cabinet", "cabinet", (110, 100), "kltb", ("cabinet", "cupboard"), openable=True, inside=True),
    ReceptacleKind("Cart", "shelf", (100, 120), "t", ("cart", "trolley")),
    ReceptacleKind("CoffeeTable", "table", (170, 60), "l", ("coffee table", "low table")),
    ReceptacleKind("CounterTop", "counter", (220, 110), "kt", ("counter", "counter top", "countertop")),
    ReceptacleKind("Desk", "table", (200, 100), "lb", ("desk",)),
    ReceptacleKind("DiningTable", "table", (210, 100), "klb", ("dining table", "table")),
    ReceptacleKind("Drawer", "drawer", (100, 60), "kltb", ("drawer",), openable=True, inside=True),
    ReceptacleKind("Dresser", "drawer", (170, 120), "lbt", ("dresser", "chest of drawers")),
    ReceptacleKind("Fridge", "fridge", (110, 230), "k", ("fridge", "refrigerator"), openable=True, inside=True),
    ReceptacleKind("GarbageCan", "bin", (70, 80), "klbt", ("garbage can", "trash can", "bin"), inside=True),
    ReceptacleKind("Microwave", "microwave", (110, 70), "k", ("microwave",), openable=True, inside=True),
    ReceptacleKind("Ottoman", "table", (120, 60), "l", ("ottoman", "footstool")),
    ReceptacleKind("Safe", "cabinet", (80, 80), "lb", ("safe",), openable=True, inside=True),
    ReceptacleKind("Shelf", "shelf", (130, 150), "klbt", ("shelf", "shelves")),
    ReceptacleKind("SideTable", "table", (100, 90), "klbt", ("side table", "end table", "night stand")),
    ReceptacleKind("SinkBasin", "basin", (150, 70), "kt", ("sink", "sink basin"), inside=True, id_type="Sink"),
    ReceptacleKind("Sofa", "seat", (240, 110), "l", ("sofa", "couch")),
    ReceptacleKind("StoveBurner", "stove", (150, 90), "k", ("stove", "stove burner", "burner")),
    ReceptacleKind("Toilet", "toilet", (90, 130), "t", ("toilet",)),
    ReceptacleKind("ToiletPaperHanger", "hanger", (60, 30), "t", ("toilet paper hanger", "holder")),
)

# Objects that may go on receptacles they would not fit or make no sense on are left out per receptacle.
NOT_ON: dict[str, tuple[str, ...]] = {
    "ToiletPaperHanger": tuple(o.type_name for o in OBJECTS if o.type_name != "ToiletPaper"),
    "Toilet": ("BaseballBat", "TennisRacket", "Laptop", "Pillow", "Box"),
    "Microwave": ("BaseballBat", "TennisRacket", "Laptop", "Pillow", "Box", "Pan", "Plunger"),
    "Drawer": ("BaseballBat", "TennisRacket", "Pillow", "Box", "BasketBall", "Kettle", "Pot", "Pan"),
    "Safe": ("BaseballBat", "TennisRacket", "Pillow", "Laptop", "BasketBall"),
}

# Colour names the instructions may use, with the RGB the renderer paints for them.
COLOURS: dict[str, tuple[int, int, int]] = {
    "red": (200, 40, 35),
    "orange": (235, 130, 30),
    "yellow": (235, 210, 50),
    "green": (60, 160, 60),
    "blue": (45, 85, 200),
    "purple": (130, 60, 160),
    "pink": (235, 130, 175),
    "brown": (125, 80, 45),
    "black": (30, 30, 32),
    "white": (235, 235, 230),
    "grey": (130, 130, 135),
}

ROOM_SCENES: dict[str, tuple[int, ...]] = {
    "k": tuple(range(1, 31)),
    "l": tuple(range(201, 231)),
    "b": tuple(range(301, 331)),
    "t": tuple(range(401, 431)),
}
UNSEEN_SCENES = (10, 219, 308, 424)  # ALFRED's valid_unseen scenes; never used for train or valid_seen


def room_of_scene(scene_num: int) -> str:
    return {0: "k", 2: "l", 3: "b", 4: "t"}[scene_num // 100]


OBJECT_BY_TYPE = {o.type_name: o for o in OBJECTS}
RECEPTACLE_BY_TYPE = {r.type_name: r for r in RECEPTACLES}


def words_of(type_name: str) -> tuple[str, ...]:
    """Natural names of an ALFRED type ('AlarmClock' -> ('alarm clock', 'clock')); slices get 'slice of ...'."""
    if type_name.endswith("Sliced"):
        base = OBJECT_BY_TYPE[type_name[: -len("Sliced")]].words[0]
        return (f"{base} slice", f"slice of {base}", f"piece of {base}")
    kind = OBJECT_BY_TYPE.get(type_name) or RECEPTACLE_BY_TYPE[type_name]
    return kind.words
