"""Station demo: presses the sponge 1 cm into the board and prints the contact force.

Run:  python scripts/station_demo.py   (same as ``python -m drake_vic.station``)
"""

from drake_vic.station import demo

if __name__ == "__main__":
    demo()
