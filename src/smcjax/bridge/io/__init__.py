"""The process the loop controls: the interface and its errors (:mod:`.base`), the simulated
rig (:mod:`.sim`), Modbus TCP (:mod:`.modbus`) and :func:`open_io` (:mod:`.url`), which picks
one of them by URL."""
