"""Files of other tools (OpenFAST decks, ``.lin``, ``.out``/``.outb``, TurbSim ``.bts``, InflowWind ``.wnd``/``.hh``,
ROSCO ``DISCON.IN``/``Cp_Ct_Cq``) turned into windcontrol objects. A layer beside ``models/``: it imports only
``errors``, ``models`` and ``linear``; never simulation or design. See :mod:`windcontrol.io.openfast`."""
