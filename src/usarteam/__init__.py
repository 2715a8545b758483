"""usarteam: semi-autonomous Urban Search and Rescue robot teams.

Layers (imports flow one way): scene <- world <- perception/mapping <- maxq/control
<- operators <- experiments/ui. ``maxq`` is a generic library and knows no USAR word.
"""

__version__ = "0.1.0"
