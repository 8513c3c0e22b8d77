"""The thesis's published figures (chapter 6 and Table 7.1), to print beside ours.

Shares as fractions. Table 7.1 rounds to whole percent; its "overall" is the mean of the three
stage accuracies. The arrow precision/recall come from the text of sections 6.1 and 6.2, computed
there from its confusion matrices (Figures 6.6 and 6.13); "none" is 0 in both because the thesis
never answered "no arrow".
"""

TABLE_7_1 = {
    "lab": {"overall": 0.80, "detection": 0.96, "angle": 0.93, "arrow": 0.52},
    "field": {"overall": 0.77, "detection": 0.91, "angle": 0.91, "arrow": 0.47},
    "final": {"overall": 0.79, "detection": 0.94, "angle": 0.92, "arrow": 0.50},
}

ARROW_POSITION = {
    "lab": {"precision": {"side": 0.56, "top": 0.96, "none": 0.0}, "recall": {"side": 0.98, "top": 0.59, "none": 0.0}},
    "field": {"precision": {"side": 0.63, "top": 0.98, "none": 0.0},
              "recall": {"side": 0.99, "top": 0.87, "none": 0.0}},
}

ARROW_DIRECTION = {
    "lab": {"precision": {"none": 0.0, "left": 0.49, "right": 0.18, "up": 0.0, "down": 0.97},
            "recall": {"none": 0.0, "left": 0.53, "right": 0.68, "up": 0.0, "down": 0.59}},
    "field": {"precision": {"none": 0.0, "left": 0.46, "right": 0.80, "up": 0.99, "down": 0.97},
              "recall": {"none": 0.0, "left": 1.0, "right": 0.89, "up": 0.99, "down": 0.99}},
}

PUBLISHED = {"table_7_1": TABLE_7_1, "arrow_position": ARROW_POSITION, "arrow_direction": ARROW_DIRECTION}
