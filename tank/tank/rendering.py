"""Drawing the tank game with pygame-ce.

`Renderer.draw(game)` paints one frame on an off-screen surface and returns it as an
``(H, W, 3)`` uint8 array (``render_mode="rgb_array"``); `Renderer.show(game, fps)` puts
the same frame in a window (``render_mode="human"``). pygame is imported on first use,
so importing this module (and the env) needs no display; `draw` never opens a window.

Frame layout, top to bottom: a HUD strip (step count, team scores, tanks alive), then
the map, one ``tile_size`` square per tile. An optional legend panel (the play tool's
key legend) sits to the right of the map.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Sequence
from typing import Any

import numpy as np

RGB = tuple[int, int, int]

# Team id -> (body, dark shade, light tint). Index = team id, as in game.team_names.
TEAM_COLOURS: tuple[RGB, RGB] = ((214, 48, 49), (41, 128, 255))
TEAM_DARK: tuple[RGB, RGB] = ((120, 22, 24), (18, 62, 140))
TEAM_LIGHT: tuple[RGB, RGB] = ((255, 170, 165), (170, 210, 255))

GROUND = (26, 26, 30)
GRID = (36, 36, 42)
BRICK = (178, 84, 36)
MORTAR = (104, 46, 18)
STONE = (150, 152, 162)
STONE_LIGHT = (215, 217, 226)
STONE_DARK = (84, 86, 96)
POINT = (255, 210, 40)
POINT_DARK = (150, 110, 0)
HP_FILL = (60, 220, 90)
HP_EMPTY = (90, 20, 20)
WRECK = (70, 70, 74)
SELECTED = (255, 240, 80)
HUD_BACKGROUND = (12, 12, 16)
HUD_TEXT = (230, 230, 230)
PANEL_BACKGROUND = (18, 18, 24)

TERRAIN_EMPTY, TERRAIN_BRICK, TERRAIN_STONE = 0, 1, 2
# facing code -> (d_col, d_row) on screen; 0 up, 1 right, 2 down, 3 left.
FACING_VECTORS = ((0, -1), (1, 0), (0, 1), (-1, 0))

LegendLine = str | tuple[str, RGB]
Message = str | Sequence[str]  # one line, or a big first line and smaller ones below it


def import_pygame() -> Any:
    """Import pygame-ce on first use, without its start-up banner."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    if not pygame.font.get_init():
        pygame.font.init()
    return pygame


class Renderer:
    """Draws a live tank game (the attributes listed in tank_interface.md) with pygame-ce.

    ``legend`` lines, if given, are drawn in a panel right of the map; a line is a string
    or a ``(text, rgb)`` pair.
    """

    def __init__(self, tile_size: int = 24, legend: Sequence[LegendLine] = ()) -> None:
        if not isinstance(tile_size, int) or tile_size < 8:
            raise ValueError(f"Renderer(tile_size={tile_size!r}): tile_size must be an int >= 8 pixels")
        self.tile_size = tile_size
        self.legend = [(line, HUD_TEXT) if isinstance(line, str) else line for line in legend]
        self._pygame: Any = None
        self._font: Any = None
        self._big_font: Any = None
        self._terrain_key: np.ndarray | None = None
        self._terrain_surface: Any = None
        self._window: Any = None
        self._clock: Any = None
        self._window_closed_by_user = False

    # ------------------------------------------------------------------ public API
    def draw(self, game: Any, *, selected: Collection[str] = (), message: Message | None = None,
             status: str | None = None) -> np.ndarray:
        """Return the frame as a uint8 array (H, W, 3), H including the HUD strip.

        ``selected`` names agents to outline (the play tool's human-controlled tanks);
        ``message`` is written across the map (e.g. "PAUSED", or lines: the first big);
        ``status`` is added to the HUD (the play tool's match tally).
        """
        frame = self._frame(game, selected, message, status)
        # surfarray is indexed (x, y); the array convention is (row, col).
        return np.ascontiguousarray(self._pygame.surfarray.array3d(frame).transpose(1, 0, 2), dtype=np.uint8)

    def show(
        self,
        game: Any,
        fps: int,
        *,
        selected: Collection[str] = (),
        message: Message | None = None,
        status: str | None = None,
        handle_events: bool = True,
    ) -> None:
        """Draw the frame in a window and wait so that calls come at most ``fps`` per second.

        With ``handle_events`` the window's event queue is drained here and closing the
        window closes it for good (later calls do nothing); the play tool passes False and
        reads the events itself.
        """
        if self._window_closed_by_user:
            return
        frame = self._frame(game, selected, message, status)
        pygame = self._pygame
        if self._window is None or self._window.get_size() != frame.get_size():
            pygame.display.init()
            self._window = pygame.display.set_mode(frame.get_size())
            pygame.display.set_caption("tank")
            self._clock = pygame.time.Clock()
        self._window.blit(frame, (0, 0))
        pygame.display.flip()
        if handle_events:
            for event in pygame.event.get():
                if event.type == pygame.QUIT:
                    self._window_closed_by_user = True
                    self.close()
                    return
        if fps > 0:
            self._clock.tick(fps)

    def close(self) -> None:
        """Close the window, if one is open. Safe to call more than once."""
        if self._window is not None:
            self._pygame.display.quit()
            self._window = None

    # ------------------------------------------------------------------ frame layout
    def _ensure_pygame(self) -> None:
        if self._pygame is None:
            self._pygame = import_pygame()
            self._font = self._pygame.font.Font(None, 20)
            self._big_font = self._pygame.font.Font(None, 40)

    def _frame(self, game: Any, selected: Collection[str], message: Message | None, status: str | None = None) -> Any:
        self._ensure_pygame()
        pygame = self._pygame
        ts = self.tile_size
        map_w, map_h = game.width * ts, game.height * ts
        hud_lines = self._hud_lines(game, map_w, status)
        line_h = self._font.get_linesize()
        hud_h = len(hud_lines) * line_h + 8
        panel_w, panel_h = self._legend_size()
        frame = pygame.Surface((map_w + panel_w, hud_h + max(map_h, panel_h)))
        frame.fill(HUD_BACKGROUND)

        self._draw_hud(frame, hud_lines, line_h)
        board = frame.subsurface((0, hud_h, map_w, map_h))
        self._draw_board(board, game, set(selected))
        if panel_w:
            self._draw_legend(frame.subsurface((map_w, hud_h, panel_w, frame.get_height() - hud_h)))
        if message:
            self._draw_message(board, message)
        return frame

    def _hud_items(self, game: Any, status: str | None) -> list[tuple[str, RGB]]:
        items = [(f"Step {game.step_count}/{game.max_steps}", HUD_TEXT)]
        for team, name in enumerate(game.team_names):
            tanks = [t for t in game.tanks if t.team == team]
            if not tanks:
                continue
            alive = sum(1 for t in tanks if t.alive)
            score = float(game.scores[team])
            items.append((f"{name.upper()} {score:.2f}  tanks {alive}/{len(tanks)}", TEAM_LIGHT[team]))
        if status:
            items.append((status, SELECTED))
        return items

    def _hud_lines(self, game: Any, width: int, status: str | None = None) -> list[list[tuple[str, RGB]]]:
        """Lay HUD items out left to right, wrapping onto a new line where the map is narrow."""
        gap = 18
        lines: list[list[tuple[str, RGB]]] = [[]]
        used = 6
        for text, colour in self._hud_items(game, status):
            w = self._font.size(text)[0]
            if lines[-1] and used + w > width:
                lines.append([])
                used = 6
            lines[-1].append((text, colour))
            used += w + gap
        return lines

    def _draw_hud(self, frame: Any, lines: list[list[tuple[str, RGB]]], line_h: int) -> None:
        y = 4
        for line in lines:
            x = 6
            for text, colour in line:
                image = self._font.render(text, True, colour)
                frame.blit(image, (x, y))
                x += image.get_width() + 18
            y += line_h

    def _legend_size(self) -> tuple[int, int]:
        if not self.legend:
            return 0, 0
        line_h = self._font.get_linesize()
        width = max(self._font.size(text)[0] for text, _ in self.legend) + 20
        return width, len(self.legend) * line_h + 16

    def _draw_legend(self, panel: Any) -> None:
        panel.fill(PANEL_BACKGROUND)
        line_h = self._font.get_linesize()
        for i, (text, colour) in enumerate(self.legend):
            panel.blit(self._font.render(text, True, colour), (10, 8 + i * line_h))

    def _draw_message(self, board: Any, message: Message) -> None:
        """``message`` on a dark band across the middle of the map: a string in the big font, or
        lines, the first big and the others below it in the small one."""
        pygame = self._pygame
        lines = [message] if isinstance(message, str) else list(message)
        images = [self._fitted(font.render(text, True, (255, 255, 255)), board.get_width() - 8)
                  for text, font in zip(lines, [self._big_font] + [self._font] * (len(lines) - 1))]
        gap = 4
        band_h = sum(image.get_height() for image in images) + gap * (len(images) - 1) + 16
        band = pygame.Surface((board.get_width(), band_h), pygame.SRCALPHA)
        band.fill((0, 0, 0, 170))
        y = (board.get_height() - band_h) // 2
        board.blit(band, (0, y))
        y += 8
        for image in images:
            board.blit(image, ((board.get_width() - image.get_width()) // 2, y))
            y += image.get_height() + gap

    def _fitted(self, image: Any, width: int) -> Any:
        """``image`` shrunk to ``width`` pixels if it is wider (a narrow map)."""
        if image.get_width() <= width:
            return image
        height = max(1, round(image.get_height() * width / image.get_width()))
        return self._pygame.transform.smoothscale(image, (width, height))

    # ------------------------------------------------------------------ the board
    def _draw_board(self, board: Any, game: Any, selected: set[str]) -> None:
        board.blit(self._terrain(game), (0, 0))
        for row, col in game.points:
            self._draw_point(board, int(row), int(col))
        for base in game.bases:
            self._draw_base(board, base)
        for tank in game.tanks:
            if not tank.alive:
                self._draw_wreck(board, tank.row, tank.col)
        for tank in game.tanks:
            if tank.alive:
                self._draw_tank(board, tank, tank.agent in selected)
        for bullet in game.bullets:
            self._draw_bullet(board, bullet)
        # HP bars last, so that nothing hides them.
        for unit in (*game.bases, *game.tanks):
            if unit.alive:
                self._draw_hp_bar(board, unit)

    def _terrain(self, game: Any) -> Any:
        """The static layer (ground, grid, walls), redrawn only when the terrain changes."""
        terrain = np.asarray(game.terrain)
        if self._terrain_key is not None and np.array_equal(self._terrain_key, terrain):
            return self._terrain_surface
        pygame = self._pygame
        ts = self.tile_size
        surface = pygame.Surface((game.width * ts, game.height * ts))
        surface.fill(GROUND)
        for row in range(game.height):
            for col in range(game.width):
                rect = pygame.Rect(col * ts, row * ts, ts, ts)
                code = int(terrain[row, col])
                if code == TERRAIN_BRICK:
                    self._draw_brick(surface, rect)
                elif code == TERRAIN_STONE:
                    self._draw_stone(surface, rect)
                else:
                    pygame.draw.rect(surface, GRID, rect, 1)
        self._terrain_key = terrain.copy()
        self._terrain_surface = surface
        return surface

    def _draw_brick(self, surface: Any, rect: Any) -> None:
        pygame = self._pygame
        surface.fill(BRICK, rect)
        half, quarter = rect.height // 2, rect.width // 4
        # Two courses of bricks, the joints of the lower one offset by half a brick.
        pygame.draw.line(surface, MORTAR, (rect.left, rect.top + half), (rect.right - 1, rect.top + half), 2)
        pygame.draw.line(surface, MORTAR, (rect.left, rect.bottom - 1), (rect.right - 1, rect.bottom - 1), 1)
        pygame.draw.line(surface, MORTAR, (rect.centerx, rect.top), (rect.centerx, rect.top + half), 2)
        for x in (rect.left + quarter, rect.right - quarter):
            pygame.draw.line(surface, MORTAR, (x, rect.top + half), (x, rect.bottom - 1), 2)

    def _draw_stone(self, surface: Any, rect: Any) -> None:
        pygame = self._pygame
        surface.fill(STONE_DARK, rect)
        bevel = max(2, rect.width // 8)
        pygame.draw.polygon(surface, STONE_LIGHT, [rect.topleft, rect.topright, rect.bottomleft])
        surface.fill(STONE, rect.inflate(-2 * bevel, -2 * bevel))

    def _tile_rect(self, row: int, col: int) -> Any:
        ts = self.tile_size
        return self._pygame.Rect(col * ts, row * ts, ts, ts)

    def _draw_point(self, board: Any, row: int, col: int) -> None:
        rect = self._tile_rect(row, col)
        r = self.tile_size * 0.38
        cx, cy = rect.center
        diamond = [(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)]
        self._pygame.draw.polygon(board, POINT, diamond)
        self._pygame.draw.polygon(board, POINT_DARK, diamond, 2)
        self._pygame.draw.circle(board, POINT_DARK, rect.center, max(2, self.tile_size // 8))

    def _draw_base(self, board: Any, base: Any) -> None:
        pygame = self._pygame
        rect = self._tile_rect(base.row, base.col).inflate(-2, -2)
        if not base.alive:
            board.fill(WRECK, rect)
            pygame.draw.line(board, TEAM_DARK[base.team], rect.topleft, rect.bottomright, 3)
            pygame.draw.line(board, TEAM_DARK[base.team], rect.topright, rect.bottomleft, 3)
            return
        board.fill(TEAM_DARK[base.team], rect)
        pygame.draw.rect(board, TEAM_COLOURS[base.team], rect, 2)
        # A flag: pole and pennant, so that a base never reads as a tank.
        pole_x = rect.left + rect.width // 3
        top, bottom = rect.top + rect.height // 4, rect.bottom - rect.height // 6
        pygame.draw.line(board, TEAM_LIGHT[base.team], (pole_x, top), (pole_x, bottom), 2)
        tip = (rect.right - rect.width // 6, top + rect.height // 6)
        pennant = [(pole_x, top), tip, (pole_x, top + rect.height // 3)]
        pygame.draw.polygon(board, TEAM_COLOURS[base.team], pennant)

    def _draw_wreck(self, board: Any, row: int, col: int) -> None:
        pygame = self._pygame
        rect = self._tile_rect(row, col).inflate(-self.tile_size // 2, -self.tile_size // 2)
        pygame.draw.line(board, WRECK, rect.topleft, rect.bottomright, 3)
        pygame.draw.line(board, WRECK, rect.topright, rect.bottomleft, 3)

    def _draw_tank(self, board: Any, tank: Any, is_selected: bool) -> None:
        pygame = self._pygame
        ts = self.tile_size
        tile = self._tile_rect(tank.row, tank.col)
        body = tile.inflate(-ts // 4, -ts // 4)
        dx, dy = FACING_VECTORS[tank.facing]
        tread = max(2, ts // 7)
        offset = tread // 2  # treads stick out a little beyond the hull
        if dx == 0:  # moving vertically: treads on the left and right
            treads = [(body.left - offset, body.top, tread, body.height),
                      (body.right - tread + offset, body.top, tread, body.height)]
        else:
            treads = [(body.left, body.top - offset, body.width, tread),
                      (body.left, body.bottom - tread + offset, body.width, tread)]
        board.fill(TEAM_COLOURS[tank.team], body)
        for t in treads:
            board.fill(TEAM_DARK[tank.team], t)
        cx, cy = tile.center
        pygame.draw.circle(board, TEAM_DARK[tank.team], (cx, cy), max(3, ts // 5))
        # The barrel reaches the tile edge in the facing direction: the tank's heading at a glance.
        tip = (cx + dx * (ts // 2 - 1), cy + dy * (ts // 2 - 1))
        pygame.draw.line(board, TEAM_LIGHT[tank.team], (cx, cy), tip, max(3, ts // 7))
        if is_selected:
            pygame.draw.rect(board, SELECTED, tile, 2)

    def _draw_bullet(self, board: Any, bullet: Any) -> None:
        pygame = self._pygame
        ts = self.tile_size
        cx, cy = self._tile_rect(bullet.row, bullet.col).center
        dx, dy = FACING_VECTORS[bullet.facing]
        # A short trail behind the bullet shows where it is heading.
        tail = (cx - dx * ts // 3, cy - dy * ts // 3)
        pygame.draw.line(board, TEAM_COLOURS[bullet.team], (cx, cy), tail, max(2, ts // 10))
        pygame.draw.circle(board, TEAM_COLOURS[bullet.team], (cx, cy), max(3, ts // 4))
        pygame.draw.circle(board, TEAM_LIGHT[bullet.team], (cx, cy), max(2, ts // 6))
        pygame.draw.circle(board, (255, 255, 255), (cx, cy), max(1, ts // 12))

    def _draw_hp_bar(self, board: Any, unit: Any) -> None:
        tile = self._tile_rect(unit.row, unit.col)
        height = max(2, self.tile_size // 8)
        bar = self._pygame.Rect(tile.left + 1, tile.top, tile.width - 2, height)
        board.fill(HP_EMPTY, bar)
        fraction = 0.0 if unit.max_hp <= 0 else min(1.0, max(0.0, float(unit.hp) / float(unit.max_hp)))
        filled = bar.copy()
        filled.width = round(bar.width * fraction)
        board.fill(HP_FILL, filled)
