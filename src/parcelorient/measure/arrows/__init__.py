"""The default arrow finder: the ISO 780 "this way up" mark, recognised by its structure.

Everything happens on the detection's crop, inside the parcel's mask and the face polygon (eroded a
little, so that box edges and the neighbouring faces are not searched):
  1. Ink (ink.py). The paper's level under each pixel is a median of the face held between its
     morphological closing and opening, so it follows tape, labels and shading wider than a mark's
     strokes. Ink is what differs from it, darker or lighter (both polarities: dark print on kraft,
     white or blue faces, white print on black ones), by more than 4 robust standard deviations of
     the face's own texture and noise, and by at least 35% of the strongest ink nearby (a local
     half-maximum, which keeps blurred strokes in shape). So the face's colour and the light level
     drop out.
  2. Hypotheses (hypotheses.py). Each blob of ink that is not convex, and each pair of nearby blobs
     of similar size of which one fits an arrow, is brought to a canonical shape by whitening its
     second moments. That undoes any affine distortion (a face seen obliquely looks square-on),
     leaving a rotation, found by correlating with the mark's own parts whitened the same way at 72
     rotations: the two arrows, and the two arrows with their bar. Parts merged by blur or small
     size (heads touching, the bar touching the tails) are still the same ink, so they fit as well
     as separate parts.
  3. Verification (verify.py). Each good fit gives an affine map from the mark's geometry
     (parcelorient.iso780) into the image; the mark's model drawn there must have ink on its arrows
     (cover) and on the wings by which the heads are wider than the shafts, paper between the
     shafts (no ink, and grey like the paper around, not like the ink), and little other ink in the
     mark's square or merged with it (stray). The bar adds to the score and may be missing.
     score = cover / (1 + 4 stray) * (1 - gap ink) * wings * paper-like gap * (0.6 + 0.4 bar), each
     factor in [0, 1]. Tape, labels, text, barcodes, a lone arrow, stains and box edges fail one of
     these.
  4. Alignment (align.py). A small or obliquely seen mark is blurred beyond what ink masks hold: its
     shafts are a pixel wide and the gap between them is grey, not paper. Where no fit verifies, the
     two that came nearest (of marks up to 48 px across) are aligned in grey levels instead: the
     mark's model, drawn anti-aliased and blurred as the camera blurs, is fitted to the face's
     image by OpenCV's ECC (enhanced correlation coefficient) affine alignment, starting from the
     fit. The mark is accepted when the correlation reaches 0.85, with the aligned model in the
     face and of about the fitted size and shape, and when it correlates clearly better (by 0.05)
     than the model aligned from the fit turned a quarter or a half turn: a blur that fits the
     mark pointing any way tells no direction and is no arrow. Text, tape, barcodes and lone
     arrows do not correlate that well with the whole mark and its paper.
MarkArrows (finder.py) runs these steps, dark ink first, then light ink, then, on a strongly
coloured face, the same in its brightest colour channel.

Convention: image vectors are (du right, dv down) in full-frame pixels; direction_deg follows
parcelorient.types.ArrowReading (counter-clockwise from +u, image-up positive, in [0, 360)); the
tip is the midpoint of the two arrows' tips.
"""

from parcelorient.measure.arrows.finder import MarkArrows

__all__ = ["MarkArrows"]
