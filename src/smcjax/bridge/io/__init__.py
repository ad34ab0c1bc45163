"""The process the loop controls: the interface and its errors (:mod:`.base`), the simulated
rig (:mod:`.sim`), the rig served over a network (:mod:`.served`), Modbus TCP
(:mod:`.modbus`), OPC UA (:mod:`.opcua`), what the networked ones share (:mod:`.net`) and
:func:`open_io` (:mod:`.url`), which picks a backend by URL."""
