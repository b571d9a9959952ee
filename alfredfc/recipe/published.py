"""The detectors ALFRED's community publishes: their class lists (the presets of ``detector.classes``), the files
with a direct link (``alfredfc weights download NAME``), and which ALFRED types a class list can name (the coverage
of ``scan``, ``stats`` and the report). Plain data, no torch: the recipe and the commands read it.

Each list gives the name of every label the file's box predictor outputs (index 0 ``__background__``), read from the
publisher's own loading code (docs/detector.md, "Published detectors", has the file references):

- ``moca``: gistvision/moca ``models/eval/eval_task.py``: ``maskrcnn_resnet50_fpn(num_classes=119)`` with
  ``classes = ['0'] + constants.OBJECTS + [ten extras]`` (``gen/constants.py``, ALFRED's ``OBJECTS`` order, which
  ``alfredfc.alfred.types.OBJECT_TYPES`` keeps); ABP and CAPEAM load the same ``weight_maskrcnn.pt``.
- ``et``: alexpashevich/E.T. ``alfred/nn/enc_visual.py`` (``RCNN.load_from_checkpoint``: the class count from
  ``roi_heads.box_predictor.cls_score.weight``, names ``enumerate(constants.OBJECTS_ACTIONS)``, ``'None'`` first).
- ``alfworld-objects``, ``alfworld-receptacles``: alfworld/alfworld 0.2.2 ``scripts/train_mrcnn.py`` trains label
  ``classes.index(name)`` (0-based, so the sorted list's first class is trained as background) with
  ``len(classes) + 1`` outputs, and ``agents/controller/mrcnn.py`` reads label L as ``classes[L]``: label L names
  sorted class L, the first class is never detected and the last output is never trained (``N/A`` here).
  ``classes`` is ``constants.OBJECTS_DETECTOR`` (73 types) or ``constants.STATIC_RECEPTACLES`` (32).
- ``film-receptacles``: soyeonm/FILM ``models/segmentation/alfworld_mrcnn.py`` (``categories = 32``, 33 outputs) and
  ``segmentation_helper.py`` (``large_idx2large_object``: label L is ``STATIC_RECEPTACLES[L]``): ALFWorld's
  receptacle list with the same off-by-one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from alfredfc.alfred.types import OBJECT_TYPES

BACKGROUND = "__background__"
UNTRAINED = "N/A"  # an output no label was trained on (COCO's unused ids, ALFWorld's last)

# torchvision's FasterRCNN_ResNet50_FPN_Weights.COCO_V1.meta["categories"] (tests/test_published.py checks it)
COCO_CLASSES: tuple[str, ...] = (
    (BACKGROUND, "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat")
    + ("traffic light", "fire hydrant", "N/A", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse")
    + ("sheep", "cow", "elephant", "bear", "zebra", "giraffe", "N/A", "backpack", "umbrella", "N/A", "N/A")
    + ("handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite", "baseball bat")
    + ("baseball glove", "skateboard", "surfboard", "tennis racket", "bottle", "N/A", "wine glass", "cup", "fork")
    + ("knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza")
    + ("donut", "cake", "chair", "couch", "potted plant", "bed", "N/A", "dining table", "N/A", "N/A", "toilet")
    + ("N/A", "tv", "laptop", "mouse", "remote", "keyboard", "cell phone", "microwave", "oven", "toaster", "sink")
    + ("refrigerator", "N/A", "book", "clock", "vase", "scissors", "teddy bear", "hair drier", "toothbrush")
)
# the ALFRED types a COCO class is the same kind of thing as (ours: COCO's own category definitions; a table is
# "dining table" only, a bottle a glass or wine bottle, not a soap or spray bottle)
COCO_ALFRED_TYPES: Mapping[str, tuple[str, ...]] = {
    "sports ball": ("BasketBall",),
    "baseball bat": ("BaseballBat",),
    "tennis racket": ("TennisRacket",),
    "bottle": ("Glassbottle", "WineBottle"),
    "cup": ("Cup", "Mug"),
    "fork": ("Fork",),
    "knife": ("Knife", "ButterKnife"),
    "spoon": ("Spoon",),
    "bowl": ("Bowl",),
    "apple": ("Apple",),
    "chair": ("Chair", "ArmChair"),
    "couch": ("Sofa",),
    "potted plant": ("HousePlant",),
    "bed": ("Bed",),
    "dining table": ("DiningTable",),
    "toilet": ("Toilet",),
    "tv": ("Television",),
    "laptop": ("Laptop",),
    "remote": ("RemoteControl",),
    "cell phone": ("CellPhone",),
    "microwave": ("Microwave",),
    "toaster": ("Toaster",),
    "sink": ("Sink", "SinkBasin"),
    "refrigerator": ("Fridge",),
    "book": ("Book",),
    "clock": ("AlarmClock",),
    "vase": ("Vase",),
    "teddy bear": ("TeddyBear",),
}

MOCA_EXTRAS = ("AppleSliced", "ShowerCurtain", "TomatoSliced", "LettuceSliced", "Lamp", "ShowerHead", "EggCracked")
MOCA_EXTRAS += ("BreadSliced", "PotatoSliced", "Faucet")
# E.T.'s alfred/gen/constants.py OBJECTS_ACTIONS after its 'None' (index 0, the background)
ET_OBJECTS = ("AlarmClock", "Apple", "AppleSliced", "ArmChair", "BaseballBat", "BasketBall", "Bathtub")
ET_OBJECTS += ("BathtubBasin", "Bed", "Book", "Bowl", "Box", "Bread", "BreadSliced", "ButterKnife", "CD", "Cabinet")
ET_OBJECTS += ("Candle", "Cart", "CellPhone", "Cloth", "CoffeeMachine", "CoffeeTable", "CounterTop", "CreditCard")
ET_OBJECTS += ("Cup", "Desk", "DeskLamp", "DiningTable", "DishSponge", "Drawer", "Dresser", "Egg", "Faucet")
ET_OBJECTS += ("FloorLamp", "Fork", "Fridge", "GarbageCan", "Glassbottle", "HandTowel", "Kettle", "KeyChain")
ET_OBJECTS += ("Knife", "Ladle", "Laptop", "Lettuce", "LettuceSliced", "Microwave", "Mug", "Newspaper", "Ottoman")
ET_OBJECTS += ("Pan", "Pen", "Pencil", "PepperShaker", "Pillow", "Plate", "Plunger", "Pot", "Potato", "PotatoSliced")
ET_OBJECTS += ("RemoteControl", "Safe", "SaltShaker", "Shelf", "SideTable", "Sink", "SinkBasin", "SoapBar")
ET_OBJECTS += ("SoapBottle", "Sofa", "Spatula", "Spoon", "SprayBottle", "Statue", "StoveBurner", "TVStand")
ET_OBJECTS += ("TennisRacket", "TissueBox", "Toilet", "ToiletPaper", "ToiletPaperHanger", "Tomato", "TomatoSliced")
ET_OBJECTS += ("Vase", "Watch", "WateringCan", "WineBottle")
# ALFWorld 0.2.2 alfworld/gen/constants.py: OBJECTS_DETECTOR and STATIC_RECEPTACLES (sorted, as it sorts them)
ALFWORLD_OBJECTS = ("AlarmClock", "Apple", "AppleSliced", "BaseballBat", "BasketBall", "Book", "Bowl", "Box", "Bread")
ALFWORLD_OBJECTS += ("BreadSliced", "ButterKnife", "CD", "Candle", "CellPhone", "Cloth", "CreditCard", "Cup")
ALFWORLD_OBJECTS += ("DeskLamp", "DishSponge", "Egg", "Faucet", "FloorLamp", "Fork", "Glassbottle", "HandTowel")
ALFWORLD_OBJECTS += ("HousePlant", "Kettle", "KeyChain", "Knife", "Ladle", "Laptop", "LaundryHamperLid", "Lettuce")
ALFWORLD_OBJECTS += ("LettuceSliced", "LightSwitch", "Mug", "Newspaper", "Pan", "PaperTowel", "PaperTowelRoll", "Pen")
ALFWORLD_OBJECTS += ("Pencil", "PepperShaker", "Pillow", "Plate", "Plunger", "Pot", "Potato", "PotatoSliced")
ALFWORLD_OBJECTS += ("RemoteControl", "SaltShaker", "ScrubBrush", "ShowerDoor", "SoapBar", "SoapBottle", "Spatula")
ALFWORLD_OBJECTS += ("Spoon", "SprayBottle", "Statue", "StoveKnob", "TeddyBear", "Television", "TennisRacket")
ALFWORLD_OBJECTS += ("TissueBox", "ToiletPaper", "ToiletPaperRoll", "Tomato", "TomatoSliced", "Towel", "Vase", "Watch")
ALFWORLD_OBJECTS += ("WateringCan", "WineBottle")
ALFWORLD_RECEPTACLES = ("ArmChair", "Bathtub", "BathtubBasin", "Bed", "Cabinet", "Cart", "CoffeeMachine")
ALFWORLD_RECEPTACLES += ("CoffeeTable", "CounterTop", "Desk", "DiningTable", "Drawer", "Dresser", "Fridge")
ALFWORLD_RECEPTACLES += ("GarbageCan", "HandTowelHolder", "LaundryHamper", "Microwave", "Ottoman", "PaintingHanger")
ALFWORLD_RECEPTACLES += ("Safe", "Shelf", "SideTable", "Sink", "SinkBasin", "Sofa", "StoveBurner", "TVStand")
ALFWORLD_RECEPTACLES += ("Toaster", "Toilet", "ToiletPaperHanger", "TowelHolder")


def alfworld_labels(sorted_classes: Sequence[str]) -> tuple[str, ...]:
    """ALFWorld's label names: label L is ``sorted_classes[L]`` (its trainer's 0-based index, read back as is), so
    the first class is the background and the last of ``len + 1`` outputs is never trained."""
    return (BACKGROUND, *sorted_classes[1:], UNTRAINED)


@dataclass(frozen=True)
class ClassPreset:
    """One ``detector.classes`` preset: the names of a published file's labels and who publishes it."""

    names: tuple[str, ...]
    publisher: str  # the repository whose loading code gives the names
    file: str  # the weights file these names belong to


CLASS_PRESETS: Mapping[str, ClassPreset] = {
    "moca": ClassPreset((BACKGROUND, *OBJECT_TYPES, *MOCA_EXTRAS), "gistvision/moca", "weight_maskrcnn.pt"),
    "et": ClassPreset((BACKGROUND, *ET_OBJECTS), "alexpashevich/E.T.", "pretrained/maskrcnn_model.pth"),
    "alfworld-objects": ClassPreset(
        alfworld_labels(ALFWORLD_OBJECTS), "alfworld/alfworld", "mrcnn_alfred_objects_sep13_004.pth"
    ),
    "alfworld-receptacles": ClassPreset(
        alfworld_labels(ALFWORLD_RECEPTACLES), "alfworld/alfworld", "train_mrcnn.py --object_types receptacles"
    ),
    "film-receptacles": ClassPreset(alfworld_labels(ALFWORLD_RECEPTACLES), "soyeonm/FILM", "receps_lr5e-3_003.pth"),
}


@dataclass(frozen=True)
class PublishedFile:
    """A published weights file with a direct link: ``sha256`` None where the publisher gives no hash."""

    url: str
    file: str
    classes: str  # its CLASS_PRESETS name
    sha256: str | None = None


PUBLISHED_FILES: Mapping[str, PublishedFile] = {
    # gistvision/moca download_model.sh
    "moca": PublishedFile(
        "https://alfred-colorswap.s3.us-east-2.amazonaws.com/weight_maskrcnn.pt", "weight_maskrcnn.pt", "moca"
    ),
    # alfworld/alfworld scripts/alfworld-download (MRCNN_URL)
    "alfworld-objects": PublishedFile(
        "https://github.com/alfworld/alfworld/releases/download/0.2.2/mrcnn_alfred_objects_sep13_004.pth",
        "mrcnn_alfred_objects_sep13_004.pth",
        "alfworld-objects",
    ),
}


def named_types(class_names: Sequence[str]) -> frozenset[str]:
    """The ALFRED types a detector with these label names can name: its labels 1.. that are ALFRED types, and for
    COCO's names the types of ``COCO_ALFRED_TYPES``."""
    named = set()
    for name in class_names[1:]:
        named.update(COCO_ALFRED_TYPES.get(name, (name,)))
    return frozenset(named)
