"""Small hand-written MDPs shared by the unit tests."""

from catmdp import MDP


def reach():
    return MDP.from_dict({"states": ["far", "near", "at"], "actions": {
        "approach": {"state": "far", "T": {"near": "3/4", "far": "1/4"}, "R": 1},
        "wait": {"state": "far", "T": {"far": 1}, "R": 0},
        "close": {"state": "near", "T": {"at": 1}, "R": 1},
        "back": {"state": "near", "T": {"far": 1}, "R": -1},
    }})


def lift():
    return MDP.from_dict({"states": ["at", "up"], "actions": {
        "raise": {"state": "at", "T": {"up": "1/2", "at": "1/2"}, "R": 2},
        "hold": {"state": "up", "T": {"up": 1}, "R": 0},
    }})
