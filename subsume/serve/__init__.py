"""The browser dashboard, ``subsume serve``: watch, steer and edit a running robot.

:mod:`subsume.serve.board` is the run's side (an observer, and the simulator's controls),
:mod:`subsume.serve.editor` the robot file's, :mod:`subsume.serve.app` the web server
(aiohttp, the ``serve`` extra, imported only here) and :mod:`subsume.serve.commands` the
command. The page (``page.html``, ``dashboard.js``, ``dashboard.css``) ships in this package
and loads nothing from the network.
"""
