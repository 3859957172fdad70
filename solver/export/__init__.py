"""Model export: VTU for ParaView (``solver.export.vtu``) and CalculiX input decks
(``solver.export.inp``, with a runner and a contact-result reader for ccx 2.20)."""
