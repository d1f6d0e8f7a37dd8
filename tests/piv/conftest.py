import sys
from pathlib import Path

# the private scene renderer lives next to the tests
sys.path.insert(0, str(Path(__file__).resolve().parent))
