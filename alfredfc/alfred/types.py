"""ALFRED's object and receptacle types: the classes of a detector that knows ALFRED.

``OBJECT_TYPES`` is ``OBJECTS`` of ALFRED's gen/constants.py (askforalfred/alfred), in its order; the five sliced
types the simulator creates when an object is cut follow. Receptacle types are in the list too (ALFRED's
constants list them among the objects).
"""

from __future__ import annotations

OBJECT_TYPES: tuple[str, ...] = (
    "AlarmClock", "Apple", "ArmChair", "BaseballBat", "BasketBall", "Bathtub", "BathtubBasin", "Bed", "Blinds",
    "Book", "Boots", "Bowl", "Box", "Bread", "ButterKnife", "Cabinet", "Candle", "Cart", "CD", "CellPhone", "Chair",
    "Cloth", "CoffeeMachine", "CounterTop", "CreditCard", "Cup", "Curtains", "Desk", "DeskLamp", "DishSponge",
    "Drawer", "Dresser", "Egg", "FloorLamp", "Footstool", "Fork", "Fridge", "GarbageCan", "Glassbottle",
    "HandTowel", "HandTowelHolder", "HousePlant", "Kettle", "KeyChain", "Knife", "Ladle", "Laptop",
    "LaundryHamper", "LaundryHamperLid", "Lettuce", "LightSwitch", "Microwave", "Mirror", "Mug", "Newspaper",
    "Ottoman", "Painting", "Pan", "PaperTowel", "PaperTowelRoll", "Pen", "Pencil", "PepperShaker", "Pillow",
    "Plate", "Plunger", "Poster", "Pot", "Potato", "RemoteControl", "Safe", "SaltShaker", "ScrubBrush", "Shelf",
    "ShowerDoor", "ShowerGlass", "Sink", "SinkBasin", "SoapBar", "SoapBottle", "Sofa", "Spatula", "Spoon",
    "SprayBottle", "Statue", "StoveBurner", "StoveKnob", "DiningTable", "CoffeeTable", "SideTable", "TeddyBear",
    "Television", "TennisRacket", "TissueBox", "Toaster", "Toilet", "ToiletPaper", "ToiletPaperHanger",
    "ToiletPaperRoll", "Tomato", "Towel", "TowelHolder", "TVStand", "Vase", "Watch", "WateringCan", "Window",
    "WineBottle",
)
SLICED_TYPES: tuple[str, ...] = ("AppleSliced", "BreadSliced", "LettuceSliced", "PotatoSliced", "TomatoSliced")
ALFRED_TYPES: tuple[str, ...] = OBJECT_TYPES + SLICED_TYPES
