"""The vehicle behind one interface (`base.Platform`): the simulator (`sim`) or the machine
(`hardware`). Import the one you need: the machine's never loads the simulator."""
