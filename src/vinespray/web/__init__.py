"""The operator's canopy editor in the browser: ``vinespray edit [ROW]``.

A local web application (Starlette on uvicorn, bound to 127.0.0.1, a random access token) whose
page draws the row in metres over a photo or a scan of the row side, edits each vine's lower and
upper foliage boundary, validates live with the messages of ``vinespray validate``, shows the
lawnmower reference with its predicted row time and liquid, saves YAML/CSV inside the working
directory and runs a kinematic simulation in the background. Modules:

- :mod:`.paths`: files the API may touch (inside the working directory only);
- :mod:`.session`: the row being edited, its validation and its reference;
- :mod:`.background`: the photo or the scan drawn behind the row;
- :mod:`.jobs`: simulations in a background thread (the only caller of the simulator);
- :mod:`.app`: the HTTP routes, the token check and the JSON errors;
- :mod:`.cli`: the ``edit`` sub-command.

The JSON API is documented in ``docs/editor.md``.
"""
