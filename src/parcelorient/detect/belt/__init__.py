"""Model-free parcel detection: whatever stands above the belt, split into parcels.

With depth and a calibrated camera, every pixel becomes a point in the belt frame; a parcel is a
connected region of points standing at least `min_height_mm` above the belt surface, inside the
belt's width. This does not care about the parcel's colour, and ignores flat things on the belt
(paper, stickers, stains). Touching parcels are separated where the depth jumps between them
(different heights, or a gap the camera sees into), then grown back to their full extent by a
watershed on the colour image. Where no depth step parts them, their top faces do: a region
that holds two top faces either shows them at two levels (heights apart by `jump_mm`, which the
camera sees joined by the taller one's side as a ramp of small steps), or at one level in a shape
no single rectangle makes, cut where a seam shows in colour (`split`; not where a face would be
left smaller than the smallest parcel, `min_area_px`); each face found then seeds the region's
watershed. That is the top camera's view; the side camera parts touching parcels
the same way by the faces it sees squarely, its parcels' near faces, in a frame turned so that
its vertical points across the belt towards the camera (`detector.facing`): a parcel behind
another shows its face at another distance, joined to the nearer one's by that one's top seen
at a slant, as a taller parcel's top is joined to a lower one's by its side seen from above
(by level alone there, and only levels with a gap between them: `touching`). Each near face
found seeds the region's watershed there too, and whatever of the region no face reached (the
near parcel's top seen from above, an end at a slant) goes to the face it lies behind: of the
faces in front of it that span its place along the belt and reach its height, the farthest
(the ends of cartons side by side, lined up, are one surface at a slant; each is its own
carton's), else to the nearest face in the image. Each parcel's
faces are told apart by their surface normals; the outline is the face asked for (`face`, a
types.Face: HORIZONTAL = the top face, for the top camera; VERTICAL = the side face turned most
towards the camera, for the side camera). A vertical face is outlined as the rectangle it is in
the belt frame, down to the belt where the parcel stands in view, and the detection then carries
the parcel's pixels as its mask (the rectangle may reach over a nearer parcel, which the mask
leaves out).

Without depth (a plain video), a belt colour model learned from the first frame stands in:
what differs from the belt's colour is a parcel. That path does care about colour and is the
weaker one; it exists so recordings without depth still run.

Segmentation works on a grid set in millimetres on the belt (`cell_mm`, 5.5: every 4th pixel of a
1280 x 720 camera 1.2 m up, every 2nd of a 640 x 480 one at 1.7 m; `grid`), which is what makes it
fast; outlines are mapped back to full-resolution pixels. Real depth (issue 15) is read as it is:
holes are filled from the farthest surface around them and narrow ridges (a cable, a strap) taken
off before segmenting; touching faces at one distance (tops of one height from above, side faces
in one line from the side) are parted at their seam, the groove their rounded edges make or the
gap between them, found in the farthest depth of each cell so that a seam a pixel wide shows
(`segment.seams`: a valley deeper than noise gives there, on the whole view and on each surface
the depth's steps part, along a line at least 40 mm long);
and a top face reaches as far below its highest points as the measured noise needs
(`settings.plateau_mm`), measured from the plane fitted to it, so that a top that tilts is one
face, made of the parcel's highest level surface and the cells beside it (`faces.top_face`: a
flap sloping through its height is none of it, and a flap parted from its carton, all slope,
shows no top face and is no parcel; its tilt is taken out when touching parcels are told apart
by level). A flap open only a little way, parted from its carton's top at the crease of its
hinge, is a region that rises evenly from a neighbour's top edge away from it: it is no parcel
either (`flaps`); from the side, such a region leans towards or away from the camera above its
carton's face, where a parcel's faces stand upright.
What is measured reads the depth as it came. A top face narrower on the belt than any parcel's
(`min_face_mm`: a sliver of a side seen at a slant, a top mostly hidden) is a part of a parcel,
not its whole top (`detection.part_of_a_face`). A parcel whose footprint lies on a lower
parcel's top stands on it, and is measured from there (`stacks`). A box is all that is seen of
its parcel: where the segmentation left a tall parcel's side seen in perspective out of its
region, the box of a top face (of what is seen of it, where the image's edge cuts it) is grown
over the points below it on its footprint (`sides`; only the box: the region, the extent and the
placement stay those of the parcel's own pixels). From the side, a detection whose box lies
within a larger one's, its surface at that one's distance, is a piece of that face the
segmentation cut off, and joins it (`detection.pieces_joined`).

One module per step, in the order `BeltDetector` (`detector`) runs them:
    settings   BeltDetectorSettings (the `[detect]` config section) and the constants steps share
    grid       the belt grid: each grid pixel's ray into the belt frame, the region of interest
    segment    foreground from depth or colour, connected parcels, grown down to the belt
    touching   touching parcels split by their top faces: levels apart, or (`split`) their shape
    flaps      a flap open part way, rising from a neighbour's top edge (leaning, from the side), is no parcel
    faces      the face each camera reads, told apart by normals, and its outline
    detection  one parcel's Detection: box, outline, confidence, mask and extent (`seen_surface`); pieces joined
    stacks     parcels standing on parcels: what each top stands on
    sides      a top face's box grown over its parcel's sides seen in perspective
"""

from parcelorient.detect.belt.detection import SURFACE_PCT, seen_surface
from parcelorient.detect.belt.detector import BeltDetector
from parcelorient.detect.belt.settings import BeltDetectorSettings

__all__ = ["SURFACE_PCT", "BeltDetector", "BeltDetectorSettings", "seen_surface"]
